"""``sgtm bench labels``: simulated label-set generation (frames per minute on the worker processes) and the
labelling page's interaction latency in Chromium with a 500-image set: opening the next image (request to
drawn) and saving (PUT to answer), as the page itself times them (``window.sgtmTimings``).

The 500-image set is filled straight in the service's SQLite database with copies of one generated frame:
what is measured is the page and the API, not how the images were made."""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx
from tqdm import tqdm

from server.bench.dashboard import latency_stats, launch_chromium, sign_in_admin
from server.testing.live_server import start, wait_for

TARGET_P95_MS = 150.0


def _fill(data_dir: Path, set_id: int, template: dict, n: int) -> None:
    src = data_dir / template["path"]
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S.%f")
    rows = []
    for i in range(n):
        rel = Path("label_sets") / str(set_id) / f"{i:05d}.png"
        (data_dir / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, data_dir / rel)
        rows.append((set_id, str(rel), template["width"], template["height"], i, stamp, stamp))
    con = sqlite3.connect(data_dir / "sgtm.db", timeout=30)
    with con:
        con.executemany(
            "INSERT INTO images (label_set_id, path, width, height, frame_n, split, status, version,"
            " created_at, updated_at) VALUES (?, ?, ?, ?, ?, 'train', 'unlabelled', 1, ?, ?)",
            rows,
        )
    con.close()


def run(frames: int = 6, images: int = 500, iterations: int = 40, progress: bool = True) -> dict:
    from playwright.sync_api import sync_playwright

    out: dict = {"target_p95_ms": TARGET_P95_MS}
    with tempfile.TemporaryDirectory(prefix="sgtm-bench-labels-") as tmp, sync_playwright() as pw:
        data = Path(tmp) / "data"
        srv = start(data, workers=2)
        try:
            api = httpx.Client(base_url=srv.url, headers=srv.token(), timeout=60)
            t0 = time.perf_counter()
            body = {"name": "generated", "source": {"kind": "sim", "n": frames, "tiers": [0, 1, 2], "seed": 0}}
            gen = api.post("/api/label-sets", json=body).json()
            bar = tqdm(total=frames, desc="simulated frames", unit="frame", disable=not progress)
            done = 0

            def finished() -> bool:
                nonlocal done
                s = api.get(f"/api/label-sets/{gen['id']}").json()
                bar.update(s["images_total"] - done)
                done = s["images_total"]
                return s["status"] != "generating"

            wait_for(finished, 3600, "the simulated label set")
            bar.close()
            wall = time.perf_counter() - t0
            out["generation"] = {
                "frames": done,
                "wall_s": round(wall, 1),
                "frames_per_min": round(done / wall * 60, 2),
                "workers": 2,
            }
            first = api.get(f"/api/label-sets/{gen['id']}/images?limit=1").json()["items"][0]
            template = {**first, "path": f"label_sets/{gen['id']}/00000.png"}
            big = api.post("/api/label-sets", json={"name": "big", "source": {"kind": "empty"}}).json()
            _fill(data, big["id"], template, images)
            browser = launch_chromium(pw)
            page = browser.new_context(viewport={"width": 1400, "height": 1000}).new_page()
            sign_in_admin(page, srv.url)
            page.goto(f"{srv.url}/label/{big['id']}")
            wait_for(lambda: page.evaluate("window.sgtmLabelReady || 0") > 0, 60, "the first image")
            bar = tqdm(total=iterations, desc="label, save, next", unit="image", disable=not progress)
            for k in range(iterations):
                p = page.evaluate("window.sgtmLabel.clientOf(200, 150)")
                page.mouse.click(p["x"], p["y"])
                n_open = sum(1 for t in page.evaluate("window.sgtmTimings") if t[0] == "open")
                page.keyboard.press("n")  # saves, then leases and draws the next image
                wait_for(
                    lambda n=n_open: sum(1 for t in page.evaluate("window.sgtmTimings") if t[0] == "open") > n,
                    60,
                    f"image {k + 2}",
                )
                bar.update(1)
            bar.close()
            timings = page.evaluate("window.sgtmTimings")
            browser.close()
            out["images"] = images
            out["open"] = latency_stats([ms for kind, ms in timings if kind == "open"])
            out["save"] = latency_stats([ms for kind, ms in timings if kind == "save"])
            labelled = api.get(f"/api/label-sets/{big['id']}").json()["images_labelled"]
            out["labelled"] = labelled
        finally:
            srv.stop()
    return out


def describe(r: dict) -> list[str]:
    g = r["generation"]
    lines = [
        f"simulated label-set generation: {g['frames']} frames in {g['wall_s']} s on {g['workers']} workers = "
        f"{g['frames_per_min']} frames per minute"
    ]
    for kind, what in (("open", "open the next image (request -> drawn)"), ("save", "save (PUT -> answered)")):
        m = r[kind]
        ok = "met" if m.get("n") and m["p95_ms"] <= r["target_p95_ms"] else "MISSED"
        lines.append(
            f"label page, {r['images']}-image set, {what}: n {m['n']}, p50 {m.get('p50_ms')} ms, "
            f"p95 {m.get('p95_ms')} ms, max {m.get('max_ms')} ms (target p95 <= {r['target_p95_ms']:g} ms): {ok}"
        )
    lines.append(f"  images labelled through the page: {r['labelled']}")
    return lines
