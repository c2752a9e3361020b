"""Browser tests: Playwright drives Debian's Chromium (``scripts/ensure_chromium.sh`` installs it; Playwright
never downloads a browser) against a real ``sgtm serve`` process with real simulated trials."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, Page, sync_playwright

from server.testing.live_server import LiveServer

CHROMIUM = os.environ.get("SGTM_CHROMIUM", "/usr/bin/chromium")
ARTIFACTS = Path(os.environ.get("SGTM_TEST_ARTIFACTS", Path(__file__).resolve().parents[2] / "test-artifacts"))


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    """Chromium for this module only: Playwright's sync API keeps an event loop running in this thread while it
    is started, which would break later tests on the same worker that call ``asyncio.run``."""
    if not shutil.which(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: run scripts/ensure_chromium.sh (make test does) or set SGTM_CHROMIUM")
    with sync_playwright() as pw:
        b = pw.chromium.launch(
            executable_path=CHROMIUM,
            headless=True,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        yield b
        b.close()


@pytest.fixture
def page(browser: Browser) -> Iterator[Page]:
    """A fresh page; every test using it also checks that no page broke the Content Security Policy (an inline
    script, an eval, a foreign or inline style would be refused and reported on the console)."""
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    ctx.set_default_timeout(30_000)
    p = ctx.new_page()
    refused: list[str] = []
    p.on("console", lambda m: refused.append(m.text) if "Content Security Policy" in m.text else None)
    yield p
    ctx.close()
    assert not refused, refused


@pytest.fixture(scope="module")
def admin(server: LiveServer) -> httpx.Client:
    """An API client with an admin token, for setting up and checking what the browser did."""
    with httpx.Client(base_url=server.url, headers=server.token(), timeout=30) as c:
        yield c


@pytest.fixture
def shots() -> Path:
    """Where the tests save screenshots (CI keeps ``test-artifacts/``)."""
    d = ARTIFACTS / "screenshots"
    d.mkdir(parents=True, exist_ok=True)
    return d
