"""Workers beside a web process that runs none, on the real PostgreSQL: a batch shared between two `sgtm worker`
processes, a kill -9 of one mid-trial (its trial requeued and finished by the other, no committed event lost),
the web process streaming a worker's events as they commit and relaying the 3-D view a worker serves, and one
robot trial at a time across robot workers."""

from __future__ import annotations

import json
import statistics
import time
from datetime import datetime

import httpx
import pytest
from websockets.sync.client import connect as ws_connect

from server.testing.live_server import start, start_worker, wait_for
from tests.helpers.sse import read_sse
from tests.helpers.viser_client import CAMERA, SUBPROTOCOL

pytestmark = pytest.mark.slow
ENV = {"SGTM_STALE_AFTER_S": "4"}  # heartbeats every second (the helpers' default): a dead worker shows in 4 s


def _trials(c: httpx.Client, h: dict, ids: list[int]) -> list[dict]:
    return [c.get(f"/api/trials/{i}", headers=h).json() for i in ids]


def _when(c: httpx.Client, h: dict, ids: list[int], cond) -> list[dict] | None:
    """The trials, once ``cond`` holds for them."""
    rows = _trials(c, h, ids)
    return rows if cond(rows) else None


def _delay_s(e: dict) -> float:
    """From the event's commit (its row's created_at) to its arrival over the stream."""
    return e["received"] - datetime.fromisoformat(json.loads(e["data"])["created_at"]).timestamp()


def test_two_workers_share_a_batch_survive_a_kill9_and_stream_to_the_web_process(tmp_path, pg_url) -> None:
    data = tmp_path / "data"
    srv = start(data, database_url=pg_url, extra_args=("--no-runner",), env=ENV)
    w1, w2 = (start_worker(data, pg_url, name, env=ENV) for name in ("w1", "w2"))
    try:
        h, c = srv.token(), httpx.Client(base_url=srv.url, timeout=30)
        assert c.get("/api/health", headers=h).json()["runner"]["enabled"] is False
        # short trials: the time cap ends each after its first action
        r = c.post("/api/batches", json={"tiers": [0], "per_tier": 2, "time_cap_s": 5}, headers=h)
        assert r.status_code == 201, r.text
        ids = r.json()["trial_ids"]
        rows = wait_for(
            lambda: _when(c, h, ids, lambda rs: all(t["status"] == "running" and t["actions"] >= 1 for t in rs)),
            300,
            "both workers to run a trial",
        )
        assert {t["worker"].split("@")[0] for t in rows} == {"w1", "w2"}
        victim = next(t for t in rows if t["worker"].startswith("w1@"))
        other = next(t for t in rows if t["worker"].startswith("w2@"))

        # kill -9 the worker of a running trial: the other worker recovers it and runs it again
        before = c.get(f"/api/trials/{victim['id']}/events", headers=h).json()
        w1.kill9()

        # the web process relays the 3-D view that runs in the other worker
        view = c.get(f"/api/trials/{other['id']}/viewer", headers=h).json()
        assert view["live"] and view["websocket_path"], view
        ws_url = srv.url.replace("http://", "ws://") + view["websocket_path"]
        with ws_connect(ws_url, subprotocols=[SUBPROTOCOL], open_timeout=10, max_size=None) as ws:
            ws.send(CAMERA)
            assert len(ws.recv(timeout=20)) > 0  # the scene viser holds for a new client, from the worker

        # meanwhile the web process streams the other worker's events as they commit (those after the backlog)
        backlog = c.get(f"/api/trials/{other['id']}/events", headers=h).json()
        fresh = read_sse(
            c,
            f"/api/trials/{other['id']}/events",
            {**h, "Last-Event-ID": str(backlog[-1]["id"])},
            stop_after=2,
            stamp=True,
        )
        fresh = [e for e in fresh if e["event"] != "end"]
        assert fresh and int(fresh[0]["id"]) > backlog[-1]["id"]
        delays = [_delay_s(e) for e in fresh]
        print(f"worker commit -> web stream: median {statistics.median(delays) * 1e3:.0f} ms over {len(delays)}")
        assert statistics.median(delays) < 1.0  # a notice, not the streams' 1 s poll (benchmarks time it)

        again = wait_for(
            lambda: (
                (t := c.get(f"/api/trials/{victim['id']}", headers=h).json())["attempt"] == 2
                and t["status"] in ("running", "succeeded")
                and t
            ),
            300,
            "the killed worker's trial to run again",
        )
        assert again["worker"].startswith("w2@")
        done = wait_for(
            lambda: _when(c, h, ids, lambda rs: all(t["status"] not in ("queued", "running") for t in rs)),
            600,
            "the batch to finish",
        )
        assert [t["status"] for t in done] == ["succeeded"] * 2, [(t["status"], t["error"]) for t in done]
        after = {e["id"]: e for e in c.get(f"/api/trials/{victim['id']}/events", headers=h).json()}
        assert all(after.get(e["id"]) == e for e in before), "an event committed before the kill changed or vanished"
        assert any(e["type"] == "service" and "died" in e["payload"]["message"] for e in after.values())
    finally:
        for p in (w1, w2, srv):
            p.stop()


def test_two_robot_workers_never_run_two_robot_trials_at_once(tmp_path, pg_url) -> None:
    data = tmp_path / "data"
    env = {**ENV, "SGTM_ROBOT_STANDIN": "true"}  # the simulator behind the robot interface, in both workers
    srv = start(data, database_url=pg_url, extra_args=("--no-runner", "--backend", "robot"), env=ENV)
    robots = [start_worker(data, pg_url, name, kinds="robot", env=env) for name in ("r1", "r2")]
    try:
        h, c = srv.token(), httpx.Client(base_url=srv.url, timeout=30)
        ids = []
        for seed in (0, 1):
            r = c.post("/api/trials", json={"tier": 0, "seed": seed, "time_cap_s": 5, "backend": "robot"}, headers=h)
            assert r.status_code == 201, r.text
            ids.append(r.json()["id"])
        most, workers = 0, set()
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline:
            rows = _trials(c, h, ids)
            now = [t for t in rows if t["status"] == "running"]
            most = max(most, len(now))
            workers |= {t["worker"].split("@")[0] for t in now}
            if all(t["status"] not in ("queued", "running") for t in rows):
                break
            time.sleep(0.1)
        assert most == 1
        assert [t["status"] for t in rows] == ["succeeded"] * 2, [(t["status"], t["error"]) for t in rows]
        assert workers <= {"r1", "r2"} and all(t["backend"] == "robot" for t in rows)
    finally:
        for p in (*robots, srv):
            p.stop()
