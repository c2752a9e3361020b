"""The runner's robot queue: one robot trial at a time, in process, beside parallel simulated trials. The
"robot" here is the simulator behind the robot backend interface (the hardware stand-in)."""

from __future__ import annotations

import asyncio

import pytest

from server.jobs.robot_backend import RobotSession
from server.robot.sim_session import build_sim_session
from tests.api.conftest import make_api, running_app

pytestmark = pytest.mark.slow


class SimulatedRobot:
    """A RobotBackend that opens the simulator for the trial's (tier, seed)."""

    def __init__(self) -> None:
        self.opened = 0

    async def open(self, spec: dict) -> RobotSession:
        self.opened += 1
        s = await asyncio.to_thread(build_sim_session, spec["tier"], spec["seed"])
        return RobotSession(s.robot, s.camera, s.truth, s.cable_radius_m, s.start_state)


async def _wait_all_finished(api, ids: list[int], timeout_s: float, sample) -> list[dict]:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while loop.time() < end:
        sample()
        rows = [(await api.client.get(f"/api/trials/{i}", headers=api.auth("viewer"))).json() for i in ids]
        if all(r["status"] not in ("queued", "running") for r in rows):
            return rows
        await asyncio.sleep(0.2)
    raise AssertionError("trials did not finish")


async def test_robot_trials_run_one_at_a_time(tmp_path, sqlite_url) -> None:
    robot = SimulatedRobot()
    async with running_app(tmp_path / "data", sqlite_url, backend="robot", workers=1, robot=robot,
                           heartbeat_s=0.5) as (app, client):
        api = await make_api(app, client)
        op = api.auth("operator")
        ids = [(await client.post("/api/trials", json={"tier": 0, "seed": s, "time_cap_s": 5, "backend": "robot"},
                                  headers=op)).json()["id"] for s in (0, 1)]
        runner = app.state.services.runner
        most = {"robot": 0}

        def sample() -> None:
            n = sum(r.kind.value == "robot_trial" for r in runner.running.values())
            most["robot"] = max(most["robot"], n)

        rows = await _wait_all_finished(api, ids, 240, sample)
        assert [r["status"] for r in rows] == ["succeeded", "succeeded"], rows
        assert most["robot"] == 1 and robot.opened == 2
        assert all(r["backend"] == "robot" and r["result"]["reason"] == "time_cap" for r in rows)
        frames = (await client.get(f"/api/trials/{ids[0]}/frames", headers=op)).json()
        assert frames  # recorded to disk and referenced like a simulated trial's


async def test_robot_trial_without_a_driver_fails_with_the_reason(tmp_path, sqlite_url) -> None:
    async with running_app(tmp_path / "data", sqlite_url, backend="robot") as (app, client):
        api = await make_api(app, client)
        tid = (await client.post("/api/trials", json={"tier": 0}, headers=api.auth("operator"))).json()["id"]
        rows = await _wait_all_finished(api, [tid], 30, lambda: None)
        assert rows[0]["status"] == "failed" and "no robot is attached" in rows[0]["error"]
