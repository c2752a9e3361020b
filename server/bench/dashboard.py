"""``sgtm bench dashboard``: how fast the trial page shows a new event, and whether the trials list stays usable
with 500 trials, in Debian's Chromium driven by Playwright against a real ``sgtm serve``.

Event latency is, per event, the browser's clock when the row appears in the page's event log minus the row's
``created_at`` (set as the event is written, just before its commit: so a slight overestimate). Both clocks are
this machine's. Events stored before the page's stream opened are backlog and not counted.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import httpx
from tqdm import tqdm

from server.bench.api import percentile
from server.testing.live_server import ADMIN_PASSWORD, LiveServer, start, wait_for

CHROMIUM = os.environ.get("SGTM_CHROMIUM", "/usr/bin/chromium")
FINAL = ("succeeded", "failed", "cancelled", "interrupted")
TARGET_EVENT_MS = 1000.0


def launch_chromium(pw):
    if not Path(CHROMIUM).exists():
        raise SystemExit(
            f"sgtm bench dashboard: {CHROMIUM} is missing; run scripts/ensure_chromium.sh "
            "(make bench does) or set SGTM_CHROMIUM"
        )
    return pw.chromium.launch(
        executable_path=CHROMIUM, headless=True, args=["--no-sandbox", "--disable-gpu", "--no-first-run"]
    )


def sign_in_admin(page, url: str) -> None:
    page.goto(f"{url}/login")
    page.get_by_label("Username").fill("admin")
    page.get_by_label("Password").fill(ADMIN_PASSWORD)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url(f"{url}/trials")


def latency_stats(ms: list[float]) -> dict:
    if not ms:
        return {"n": 0}
    return {
        "n": len(ms),
        "p50_ms": round(percentile(ms, 0.5), 1),
        "p95_ms": round(percentile(ms, 0.95), 1),
        "max_ms": round(max(ms), 1),
        "mean_ms": round(statistics.fmean(ms), 1),
    }


def _watch_trial(browser, srv: LiveServer, api: httpx.Client, seed: int, cap_s: float, with_view: bool) -> dict:
    """Open the page of a new trial and watch it to the end; returns live-event latencies and long tasks."""
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    if not with_view:
        page.route("**/viewer/**", lambda route: route.abort())
    page.add_init_script(
        "window.__longTasks = []; new PerformanceObserver((l) => { for (const e of l.getEntries()) "
        "window.__longTasks.push(e.duration); }).observe({type: 'longtask', buffered: true});"
    )
    sign_in_admin(page, srv.url)
    tid = api.post("/api/trials", json={"tier": 1, "seed": seed, "time_cap_s": cap_s}).json()["id"]
    page.goto(f"{srv.url}/trials/{tid}")
    wait_for(lambda: any(w in page.get_by_role("status").inner_text() for w in FINAL), 600, f"trial {tid} to finish")
    page.wait_for_function("document.getElementById('stream-state').textContent === 'complete'", timeout=60_000)
    shown = page.evaluate("window.sgtmShown")
    opened = page.evaluate("window.sgtmOpenedAt") or 0
    longtasks = page.evaluate("window.__longTasks")
    clients = api.get(f"/api/trials/{tid}/viewer").json()
    ctx.close()
    live = [s - st for _, st, s in shown if st >= opened]
    return {
        "trial": tid,
        "events": len(shown),
        "live": live,
        "longtask_ms": longtasks,
        "recording": clients["recording"] is not None,
    }


def _list_of_500(browser, srv: LiveServer, api: httpx.Client, n: int, progress: bool) -> dict:
    bar = tqdm(total=n, desc="trials", unit="trial", disable=not progress)
    for i in range(n):
        api.post("/api/trials", json={"tier": i % 3, "seed": i})
        bar.update(1)
    bar.close()
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    page.add_init_script(
        "window.__longTasks = []; new PerformanceObserver((l) => { for (const e of l.getEntries()) "
        "window.__longTasks.push(e.duration); }).observe({type: 'longtask', buffered: true});"
    )
    sign_in_admin(page, srv.url)
    loads = []
    for path in ("/trials", "/trials?page=10", "/trials?tier=2", "/metrics"):
        t0 = time.perf_counter()
        page.goto(srv.url + path, wait_until="load")
        loads.append(
            {
                "path": path,
                "load_ms": round((time.perf_counter() - t0) * 1000, 1),
                "bytes": len(page.content().encode()),
            }
        )
    page.goto(f"{srv.url}/trials")
    total_text = page.locator("#trial-table p.muted").inner_text()
    refreshes = []
    page.on(
        "requestfinished",
        lambda r: refreshes.append(r) if "/trials" in r.url and r.resource_type in ("xhr", "fetch") else None,
    )
    time.sleep(10.0)  # the live refresh runs every 2 s
    longtasks = page.evaluate("window.__longTasks")
    ctx.close()
    frag = []
    for _ in range(50):
        t0 = time.perf_counter()
        r = api.get("/trials", headers={"HX-Request": "true"})
        frag.append((time.perf_counter() - t0) * 1000)
        assert r.status_code == 200
    return {
        "trials": n,
        "listed": total_text,
        "page_loads": loads,
        "live_refreshes_in_10_s": len(refreshes),
        "fragment": latency_stats(frag),
        "longtasks": len(longtasks),
        "longest_task_ms": round(max(longtasks), 1) if longtasks else 0.0,
    }


def run(trials: int = 2, cap_s: float = 20.0, list_size: int = 500, progress: bool = True) -> dict:
    from playwright.sync_api import sync_playwright

    out: dict = {"target_event_ms": TARGET_EVENT_MS}
    with tempfile.TemporaryDirectory(prefix="sgtm-bench-dash-") as tmp, sync_playwright() as pw:
        browser = launch_chromium(pw)
        srv = start(Path(tmp) / "live", workers=1)
        try:
            api = httpx.Client(base_url=srv.url, headers=srv.token(), timeout=30)
            runs: dict[str, list[dict]] = {"with_view": [], "without_view": []}
            bar = tqdm(total=2 * trials, desc="watched trials", unit="trial", disable=not progress)
            for k in range(trials):
                for mode in runs:
                    runs[mode].append(_watch_trial(browser, srv, api, 3 + k, cap_s, mode == "with_view"))
                    bar.update(1)
            bar.close()
            for mode, rs in runs.items():
                lat = [x for r in rs for x in r["live"]]
                lt = [x for r in rs for x in r["longtask_ms"]]
                out[mode] = {
                    **latency_stats(lat),
                    "trials": len(rs),
                    "events": sum(r["events"] for r in rs),
                    "over_target": sum(x > TARGET_EVENT_MS for x in lat),
                    "longtasks": len(lt),
                    "longest_task_ms": round(max(lt), 1) if lt else 0.0,
                    "recordings": sum(r["recording"] for r in rs),
                }
        finally:
            srv.stop()
        quiet = start(Path(tmp) / "list", env={"SGTM_RUN_JOBS": "false"})
        try:
            api = httpx.Client(base_url=quiet.url, headers=quiet.token(), timeout=30)
            out["list"] = _list_of_500(browser, quiet, api, list_size, progress)
        finally:
            quiet.stop()
        browser.close()
    return out


def describe(r: dict) -> list[str]:
    lines = []
    for mode, label in (("with_view", "with the 3-D view open"), ("without_view", "without the 3-D view")):
        m = r[mode]
        ok = "met" if m.get("n") and m["max_ms"] <= r["target_event_ms"] else "MISSED"
        lines.append(
            f"event stored -> shown on the trial page, {label}: {m['n']} live events over {m['trials']} "
            f"trials; p50 {m.get('p50_ms')} ms, p95 {m.get('p95_ms')} ms, max {m.get('max_ms')} ms; "
            f"{m['over_target']} over {r['target_event_ms']:g} ms (target: all within): {ok}"
        )
        lines.append(
            f"  page long tasks: {m['longtasks']} (longest {m['longest_task_ms']} ms); "
            f".viser recordings kept: {m['recordings']}/{m['trials']}"
        )
    li = r["list"]
    lines.append(f"trials list with {li['trials']} trials ({li['listed']}):")
    for p in li["page_loads"]:
        lines.append(f"  {p['path']}: loaded in {p['load_ms']} ms, {p['bytes'] / 1024:.0f} KiB of HTML")
    f = li["fragment"]
    lines.append(
        f"  live refresh: {li['live_refreshes_in_10_s']} refreshes in 10 s; the table fragment takes "
        f"p50 {f['p50_ms']} ms, p95 {f['p95_ms']} ms; page long tasks {li['longtasks']} "
        f"(longest {li['longest_task_ms']} ms)"
    )
    return lines
