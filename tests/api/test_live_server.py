"""The service under a real uvicorn process with real simulated trials: live events over SSE resumed with
Last-Event-ID, frames, metrics, and a cancel that lands in the middle of a primitive."""

from __future__ import annotations

import json

import cv2
import httpx
import numpy as np
import pytest

from server.testing.live_server import LiveServer, wait_for
from tests.helpers.sse import read_sse

pytestmark = pytest.mark.slow
LIVE_SERVER_WORKERS = 2  # two trials at once: the stream test's and the cancel test's


_sse = read_sse


def test_trial_streams_resumes_and_serves_frames(server: LiveServer) -> None:
    h = server.token()
    c = httpx.Client(base_url=server.url, timeout=30)
    t = c.post("/api/trials", json={"tier": 1, "seed": 3, "time_cap_s": 8}, headers=h).json()
    url = f"/api/trials/{t['id']}/events"
    first = _sse(c, url, h, stop_after=4)
    assert [e["event"] for e in first[:2]] == ["trial_started", "ground_truth"]
    rest = _sse(c, url, {**h, "Last-Event-ID": first[-1]["id"]})
    assert rest[-1]["event"] == "end" and json.loads(rest[-1]["data"])["status"] == "succeeded"
    streamed = [int(e["id"]) for e in first + rest[:-1]]
    listed = [e["id"] for e in c.get(url, headers=h).json()]
    assert streamed == listed and streamed == sorted(set(streamed))  # no gap, no repeat across the reconnect
    assert json.loads(rest[-2]["data"])["type"] == "trial_finished"

    trial = c.get(f"/api/trials/{t['id']}", headers=h).json()
    assert trial["status"] == "succeeded" and trial["result"]["tier"] == 1 and trial["actions"] >= 1
    assert trial["clock_s"] >= 8
    frames = c.get(f"/api/trials/{t['id']}/frames", headers=h).json()
    assert frames and frames[0]["n"] == 0
    gray = cv2.imdecode(
        np.frombuffer(c.get(frames[0]["urls"]["gray"], headers=h).content, np.uint8), cv2.IMREAD_UNCHANGED
    )
    depth = cv2.imdecode(
        np.frombuffer(c.get(frames[0]["urls"]["depth"], headers=h).content, np.uint8), cv2.IMREAD_UNCHANGED
    )
    over = cv2.imdecode(
        np.frombuffer(c.get(frames[0]["urls"]["overlay"], headers=h).content, np.uint8), cv2.IMREAD_UNCHANGED
    )
    assert gray.ndim == 2 and depth.dtype == np.uint16 and over.shape == (*gray.shape, 3)
    assert (over != cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)).any()  # detections drawn
    import io

    pts = np.load(io.BytesIO(c.get(frames[0]["urls"]["points"], headers=h).content))
    assert pts.shape == (*gray.shape, 3)
    valid = depth > 0
    assert np.abs(pts[valid][:, 2]).max() < 0.5  # table-top points in the base frame, not camera depth
    m = c.get("/api/metrics?tier=1", headers=h).json()
    assert m["trials"] >= 1


def test_cancel_during_a_primitive(server: LiveServer) -> None:
    h = server.token()
    c = httpx.Client(base_url=server.url, timeout=30)
    t = c.post("/api/trials", json={"tier": 1, "seed": 6, "time_cap_s": 900}, headers=h).json()
    url = f"/api/trials/{t['id']}/events"

    def in_action():
        ev = c.get(url, headers=h).json()
        started = [e for e in ev if e["type"] == "action_started"]
        finished = {e["payload"]["index"] for e in ev if e["type"] == "action_finished"}
        return started and started[-1]["payload"]["index"] not in finished and started[-1]

    action = wait_for(in_action, 600, "a primitive to start")
    r = c.post(f"/api/trials/{t['id']}/cancel", headers=h)
    assert r.status_code == 200 and r.json()["cancel_requested"]
    wait_for(
        lambda: c.get(f"/api/trials/{t['id']}", headers=h).json()["status"] == "cancelled", 90, "the trial to stop"
    )
    ev = c.get(url, headers=h).json()
    fin = [e for e in ev if e["type"] == "action_finished" and e["payload"]["index"] == action["payload"]["index"]]
    assert fin and fin[0]["payload"]["outcome"] == "cancelled"
    end = ev[-1]["payload"]
    assert end["type"] == "trial_finished" and end["reason"] == "cancelled" and end["safe_stop"] is True
    assert c.post(f"/api/trials/{t['id']}/cancel", headers=h).status_code == 409
