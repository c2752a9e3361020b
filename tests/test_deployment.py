"""The deployment files: docker-compose.yml describes the topology (no Docker here, so its shape is checked), and
scripts/run-cluster.sh starts the same topology as local processes: it serves, its workers run a trial, and a
SIGTERM stops every process it started."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
import yaml
from sqlalchemy.engine import make_url

from server.testing.live_server import ADMIN_PASSWORD, free_port, wait_for
from server.testing.postgres import scratch_database
from tests.conftest import PG_URL

ROOT = Path(__file__).resolve().parents[1]


def test_compose_has_the_topology_with_health_checks_and_a_data_volume() -> None:
    d = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    s = d["services"]
    assert {"postgres", "api", "worker-sim", "worker-robot"} <= set(s)
    assert "--no-runner" in s["api"]["command"]
    assert s["worker-sim"]["deploy"]["replicas"] >= 2 and "sim,train" in s["worker-sim"]["command"]
    assert s["worker-robot"]["profiles"] == ["robot"] and "--robot-config" in s["worker-robot"]["command"]
    assert all("healthcheck" in svc for svc in s.values())
    assert {"data", "pgdata"} <= set(d["volumes"])
    assert all("data:/data" in svc["volumes"] for name, svc in s.items() if name != "postgres")


@pytest.mark.slow
def test_run_cluster_serves_runs_a_trial_on_its_workers_and_stops_cleanly(tmp_path) -> None:
    with scratch_database(PG_URL, "sgtm_cluster") as db_url:
        _run_cluster(tmp_path, make_url(db_url).database)


def _group(pgid: int) -> list[str]:
    """The processes still in the script's process group."""
    return subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True, text=True).stdout.split()


def _run_cluster(tmp_path: Path, db: str) -> None:
    port = free_port()
    server = PG_URL.rsplit("/", 1)[0]
    env = {**os.environ, "SGTM_ADMIN_PASSWORD": ADMIN_PASSWORD, "SGTM_CLUSTER_PG": server, "SGTM_HEARTBEAT_S": "1"}
    env["SGTM_SHIPPED_MODELS"] = "false"
    log = tmp_path / "cluster.log"
    cmd = ["bash", "scripts/run-cluster.sh", "--port", str(port), "--database", db, "--data-dir", str(tmp_path / "d")]
    with open(log, "wb") as fh:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:

        def up() -> bool:
            assert proc.poll() is None, log.read_text()
            try:
                return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 180, "the cluster's api")
        wait_for(lambda: log.read_text().count(": taking sim,train") == 2, 120, "both workers")
        c = httpx.Client(base_url=url, timeout=30)
        r = c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        h = {"X-CSRF-Token": r.json()["csrf_token"]}
        tid = c.post("/api/trials", json={"tier": 0, "seed": 3, "time_cap_s": 5}, headers=h).json()["id"]
        t = wait_for(
            lambda: (t := c.get(f"/api/trials/{tid}").json())["status"] not in ("queued", "running") and t,
            600,
            "the trial to finish",
        )
        assert t["status"] == "succeeded" and t["worker"].split("@")[0] in ("sim-1", "sim-2"), t
        assert c.get("/api/health").json()["runner"]["enabled"] is False
        assert len(_group(proc.pid)) >= 4  # the script, the api and two workers
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)
        # the workers' own helpers (a trial child, multiprocessing's resource tracker) exit just after them
        deadline = time.monotonic() + 15
        while (left := _group(proc.pid)) and time.monotonic() < deadline:
            time.sleep(0.2)
        if left:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not left, f"processes outlived the cluster: {left}"
