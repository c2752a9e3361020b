"""The Training pages in a real browser against a real service: an operator launches a run from the form, watches
its loss and validation curves fill in live until it succeeds, and activates its model; a viewer sees the runs
and models without the form or the buttons."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from playwright.sync_api import Page, expect

from server.db.engine import make_engine, make_sessionmaker
from server.testing.live_server import LiveServer, wait_for
from tests.helpers.browser import sign_in
from tests.helpers.label_sets import synthetic_label_set

pytestmark = pytest.mark.slow


def _set(server: LiveServer, n: int) -> int:
    async def go() -> int:
        engine = make_engine(f"sqlite+aiosqlite:///{(server.data_dir / 'sgtm.db').resolve()}")
        try:
            return await synthetic_label_set(make_sessionmaker(engine), server.data_dir, n, name="browser training")
        finally:
            await engine.dispose()

    # in a thread of its own: Playwright's sync API keeps an event loop running in this one
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, go()).result()


def test_an_operator_trains_watches_the_curves_and_activates_the_model(
    server: LiveServer, page: Page, admin: httpx.Client, shots
) -> None:
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    set_id = _set(server, 12)
    r = admin.post("/api/users", json={"username": "otto", "password": "otto-password", "role": "operator"})
    assert r.status_code in (201, 409), r.text
    sign_in(page, server.url, "otto", "otto-password")
    page.get_by_role("navigation").get_by_role("link", name="Training").click()
    form = page.locator("#new-run")
    form.get_by_label("Role").select_option("endpoints")
    expect(form.get_by_label("Network")).to_have_value("compact_heatmap")
    form.get_by_label("Label set").select_option(str(set_id))
    form.get_by_label("Epochs").fill("3")
    page.get_by_role("button", name="Start training").click()
    page.wait_for_url("**/training/*")
    wait_for(
        lambda: page.evaluate("window.sgtmTraining && window.sgtmTraining.last()?.status") == "succeeded",
        600,
        "the run to succeed",
    )
    expect(page.locator("#epochs tbody tr")).to_have_count(3)
    assert page.locator("#loss-chart path").count() >= 1 and page.locator("#val-chart path").count() >= 1
    expect(page.locator("#status")).to_have_text("succeeded")
    page.screenshot(path=str(shots / "training-run.png"), full_page=True)

    page.goto(f"{server.url}/training")
    row = page.locator("#models tr", has_text="endpoints")
    expect(row.first).to_contain_text("trained")
    row.first.get_by_role("button", name="Activate").click()
    expect(row.first).to_contain_text("active")
    page.screenshot(path=str(shots / "training.png"), full_page=True)
    assert admin.get("/api/models?role=endpoints").json()[0]["active"]
    assert errors == []


def test_a_viewer_sees_runs_and_models_without_controls(server: LiveServer, page: Page, admin: httpx.Client) -> None:
    r = admin.post("/api/users", json={"username": "vera", "password": "vera-password", "role": "viewer"})
    assert r.status_code in (201, 409), r.text
    sign_in(page, server.url, "vera", "vera-password")
    page.goto(f"{server.url}/training")
    expect(page.locator("#runs tbody tr").first).not_to_contain_text("Loading")
    assert page.locator("#new-run").count() == 0
    assert page.locator("#models button").count() == 0
