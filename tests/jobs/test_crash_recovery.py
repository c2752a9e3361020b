"""kill -9 the service while a simulated trial runs, then restart it: the trial is requeued (or interrupted, as
configured), every event committed before the crash is intact, the worker process did not outlive the service,
and the database is sound."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import httpx
import pytest

from server.testing.live_server import start, wait_for

pytestmark = pytest.mark.slow


def _run(tmp_path: Path, url: str | None, policy: str) -> None:
    data = tmp_path / "data"
    env = {"SGTM_SIM_CRASH_POLICY": policy}
    srv = start(data, database_url=url, workers=1, env=env)
    h = srv.token()
    c = httpx.Client(base_url=srv.url, timeout=30)
    tid = c.post("/api/trials", json={"tier": 0, "seed": 5, "time_cap_s": 900}, headers=h).json()["id"]
    ev_url = f"/api/trials/{tid}/events"
    wait_for(lambda: len(c.get(ev_url, headers=h).json()) >= 6, 600, "the trial to log six events")
    kids = srv.children()
    assert kids, "the simulated trial runs in a child process"
    before = c.get(ev_url, headers=h).json()
    srv.kill9()
    wait_for(
        lambda: not any(Path(f"/proc/{k}").exists() and "zombie" not in _state(k) for k in kids),
        20,
        "the orphaned trial process to exit",
    )
    if url is None:
        con = sqlite3.connect(data / "sgtm.db")
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        con.close()

    srv = start(data, database_url=url, workers=1, env=env)
    try:
        c = httpx.Client(base_url=srv.url, timeout=30)
        h = srv.token()
        want = "running" if policy == "requeue" else "interrupted"
        trial = wait_for(
            lambda: (t := c.get(f"/api/trials/{tid}", headers=h).json())["status"] == want and t,
            60,
            f"the trial to be {want}",
        )
        after = c.get(ev_url, headers=h).json()
        kept = {e["id"]: e for e in after}
        assert all(kept.get(e["id"]) == e for e in before), "an event committed before the crash changed or vanished"
        note = [e for e in after if e["type"] == "service"]
        assert note and "died" in note[0]["payload"]["message"]
        if policy == "requeue":
            assert trial["attempt"] == 2
            # The second attempt starts up as the first did (scene, world, imports at the workers' nice level), and
            # gets the first attempt's hang guard: a loaded CI machine took over 60 s.
            wait_for(
                lambda: any(e["attempt"] == 2 for e in c.get(ev_url, headers=h).json()),
                600,
                "the second attempt to log events",
            )
            assert c.post(f"/api/trials/{tid}/cancel", headers=h).status_code == 200
            wait_for(lambda: c.get(f"/api/trials/{tid}", headers=h).json()["status"] == "cancelled", 90, "cancel")
        else:
            assert "interrupted" in trial["error"] and trial["attempt"] == 1
            # Not retried: a trial queued after it is claimed (claims go by priority, then age), and it stays put.
            later = c.post("/api/trials", json={"tier": 0, "seed": 1, "time_cap_s": 60}, headers=h).json()["id"]
            wait_for(
                lambda: c.get(f"/api/trials/{later}", headers=h).json()["status"] != "queued",
                600,
                "the runner to claim a later trial",
            )
            assert c.get(f"/api/trials/{tid}", headers=h).json()["status"] == "interrupted"
        assert c.get("/api/health").json()["status"] == "ok"
    finally:
        srv.stop()


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/status").read_text().split("State:")[1].split("\n")[0].lower()
    except (OSError, IndexError):
        return "gone"


@pytest.mark.parametrize("policy", ["requeue", "interrupt"])
def test_kill9_on_sqlite(tmp_path: Path, policy: str) -> None:
    _run(tmp_path, None, policy)


def test_kill9_on_postgresql(tmp_path: Path, pg_url: str) -> None:
    _run(tmp_path, pg_url, "requeue")
