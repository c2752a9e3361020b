"""The dashboard in a real browser: sign in, launch a simulated trial, watch it live to its end (status, event
log over SSE with a dropped stream resumed, frame overlay, filmstrip, timeline, metrics), the 3-D view through
the relay, a failure mode logged, the metrics page; a viewer's page has no controls; errors read clearly."""

from __future__ import annotations

import re
import time

import httpx
import pytest
from playwright.sync_api import Page, expect

from server.testing.live_server import LiveServer, wait_for
from tests.helpers.browser import sign_in

pytestmark = pytest.mark.slow
FINAL = re.compile(r"succeeded|failed|cancelled|interrupted")


def _errors(page: Page) -> list[str]:
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    return errors


def test_a_bad_login_shows_an_error(server: LiveServer, page: Page) -> None:
    page.goto(f"{server.url}/trials")
    expect(page).to_have_url(re.compile(r"/login\?next=%2Ftrials$"))
    page.get_by_label("Username").fill("admin")
    page.get_by_label("Password").fill("not the password")
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("alert").filter(has_text="Wrong username or password")).to_be_visible()
    expect(page).to_have_url(re.compile(r"/login"))


def test_an_operator_runs_a_trial_and_reviews_it(server: LiveServer, page: Page, admin: httpx.Client, shots) -> None:
    errors = _errors(page)
    sign_in(page, server.url)
    nav = page.get_by_role("navigation")
    expect(nav.get_by_role("link", name="Trials")).to_be_visible()
    nav.get_by_role("link", name="Launch", exact=True).click()

    # an API error reads as a sentence: this service has no robot attached
    page.get_by_label("Tier").select_option("1")
    form = page.locator("#trial-form")
    form.get_by_label("Backend", exact=True).select_option("robot")
    page.get_by_role("button", name="Start trial").click()
    expect(form.get_by_role("alert")).to_contain_text("no robot is attached")

    form.get_by_label("Backend", exact=True).select_option("sim")
    form.get_by_label("Seed").fill("3")
    form.get_by_label("Time cap (s)").fill("12")
    page.screenshot(path=shots / "launch.png", full_page=True)
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"/trials/\d+$"))
    trial_id = int(page.url.rsplit("/", 1)[1])
    status = page.get_by_role("status")
    expect(status).to_contain_text(re.compile("queued|running"))

    # the 3-D view connects through the relay while the trial runs
    wait_for(
        lambda: admin.get(f"/api/trials/{trial_id}/viewer").json()["clients"] >= 1,
        600,
        "a viser client through the relay",
    )
    expect(page.locator("#viewer")).to_have_attribute("src", re.compile(r"websocket=ws"))
    page.evaluate("sgtmReconnect()")  # a dropped stream: the new one resumes after the last event seen
    expect(page.locator("#current-primitive")).to_contain_text(re.compile(r"running \w+"), timeout=600_000)
    page.screenshot(path=shots / "trial-live.png", full_page=True)

    expect(status).to_contain_text(FINAL, timeout=900_000)
    expect(status).to_contain_text("succeeded")
    expect(page.locator("#stream-state")).to_have_text("complete", timeout=30_000)
    events = admin.get(f"/api/trials/{trial_id}/events").json()
    shown = page.locator("#events tr").evaluate_all("rows => rows.map(r => Number(r.dataset.eventId))")
    assert sorted(shown) == [e["id"] for e in events]  # every stored event, once, across the reconnect
    assert page.evaluate("window.sgtmDuplicates") == 0
    expect(page.locator("#events")).to_contain_text("trial_finished")

    frame = page.locator("#latest-frame")
    expect(frame).to_have_attribute("src", re.compile(r"/frames/\d+/overlay\.png"))
    wait_for(lambda: page.evaluate("document.getElementById('latest-frame').naturalWidth") > 0, 30, "the overlay image")
    assert page.locator("#filmstrip img").count() == len(admin.get(f"/api/trials/{trial_id}/frames").json()) >= 1
    assert page.locator("#timeline .tl-row").count() >= 1
    expect(page.locator("#metrics")).to_contain_text("Reason")
    expect(page.locator("#viewer")).to_have_attribute("src", re.compile(r"playbackPath="), timeout=30_000)

    page.get_by_label("Failure mode").select_option("C")
    page.get_by_label("Note").fill("a loop read as a knot during tracing")
    page.get_by_role("button", name="Log failure mode").click()
    expect(page.locator("#failures")).to_contain_text("a loop read as a knot during tracing")
    assert "C" in admin.get(f"/api/trials/{trial_id}").json()["failure_modes"]
    time.sleep(3.0)  # let the replay fade in before the picture
    page.screenshot(path=shots / "trial.png", full_page=True)

    nav.get_by_role("link", name="Metrics").click()
    expect(page.get_by_role("heading", name="Tier 1")).to_be_visible()
    expect(page.locator("svg.chart")).to_have_count(3)
    expect(page.locator("main")).to_contain_text("1 finished trial")
    page.screenshot(path=shots / "metrics.png", full_page=True)

    nav.get_by_role("link", name="Trials").click()
    expect(page.locator(f'a[href="/trials/{trial_id}"]')).to_be_visible()
    page.screenshot(path=shots / "trials.png", full_page=True)
    assert errors == []


def test_a_viewer_sees_no_launch_or_cancel(server: LiveServer, page: Page, admin: httpx.Client) -> None:
    r = admin.post("/api/users", json={"username": "watcher", "password": "watcher-password", "role": "viewer"})
    assert r.status_code in (201, 409), r.text
    queued = admin.post("/api/trials", json={"tier": 0, "seed": 1, "time_cap_s": 5}).json()
    sign_in(page, server.url, "watcher", "watcher-password")
    nav = page.get_by_role("navigation")
    expect(nav.get_by_role("link", name="Metrics")).to_be_visible()
    expect(nav.get_by_role("link", name="Launch", exact=True)).to_have_count(0)
    expect(page.get_by_role("link", name="Launch a trial")).to_have_count(0)
    page.goto(f"{server.url}/trials/{queued['id']}")
    expect(page.get_by_role("status")).to_contain_text(re.compile("queued|running|succeeded"))
    expect(page.get_by_role("button", name="Cancel trial")).to_have_count(0)
    expect(page.get_by_role("button", name="Log failure mode")).to_have_count(0)
    page.goto(f"{server.url}/trials/new")
    expect(page.get_by_role("button", name="Start trial")).to_have_count(0)
    expect(page.locator("main")).to_contain_text("needs the operator role")


def test_the_api_docs_page_renders_from_packaged_files(server: LiveServer, page: Page) -> None:
    sign_in(page, server.url)
    errors = _errors(page)
    page.goto(f"{server.url}/api/docs")
    expect(page.locator(".opblock").first).to_be_visible()  # Swagger UI drew the operations
    assert page.locator(".opblock").count() > 30 and not errors
