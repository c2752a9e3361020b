"""The runner's robot queue: one robot trial at a time, in process, beside parallel simulated trials. The
"robot" here is the simulator behind the robot backend interface (the hardware stand-in)."""

from __future__ import annotations

import asyncio

import pytest

from server.jobs.robot_backend import SimulatorStandIn
from server.robot.session import RobotSession
from tests.helpers.api import make_api, running_app
from tests.helpers.db import ONLY_SQLITE

pytestmark = pytest.mark.slow


class SimulatedRobot(SimulatorStandIn):
    """The simulator stand-in, counting the sessions it opens."""

    def __init__(self) -> None:
        self.opened = 0

    async def open(self, spec: dict) -> RobotSession:
        self.opened += 1
        return await super().open(spec)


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


@ONLY_SQLITE
async def test_robot_trials_run_one_at_a_time(tmp_path, db_url) -> None:
    robot = SimulatedRobot()
    async with running_app(tmp_path / "data", db_url, backend="robot", workers=2, robot=robot, heartbeat_s=0.5) as (
        app,
        client,
    ):
        api = await make_api(app, client)
        op = api.auth("operator")
        a, b = [
            (
                await client.post(
                    "/api/trials", json={"tier": 0, "seed": s, "time_cap_s": 600, "backend": "robot"}, headers=op
                )
            ).json()["id"]
            for s in (0, 1)
        ]
        sim = (
            await client.post(
                "/api/trials", json={"tier": 0, "seed": 2, "time_cap_s": 600, "backend": "sim"}, headers=op
            )
        ).json()["id"]
        runner = app.state.services.runner
        most = {"robot": 0}

        def sample() -> None:
            most["robot"] = max(most["robot"], sum(r.kind.value == "robot_trial" for r in runner.running.values()))

        async def status(i: int) -> str:
            return (await client.get(f"/api/trials/{i}", headers=op)).json()["status"]

        async def until(cond, what: str, timeout_s: float = 600) -> None:
            loop = asyncio.get_running_loop()
            end = loop.time() + timeout_s
            while not await cond():
                sample()
                assert loop.time() < end, what
                await asyncio.sleep(0.2)

        async def acting(i: int) -> bool:
            ev = (await client.get(f"/api/trials/{i}/events?type=action_started", headers=op)).json()
            return bool(ev)

        await until(lambda: acting(a), "the first robot trial to act")
        # a worker process builds the simulated trial: on a loaded host that takes minutes, so the hang guard is long
        await until(lambda: acting(sim), "the simulated trial to run beside it")
        assert await status(b) == "queued"  # the robot is busy: the second robot trial waits
        await client.post(f"/api/trials/{a}/cancel", headers=op)
        await until(lambda: acting(b), "the second robot trial to start once the first stopped")
        assert await status(a) == "cancelled"
        for i in (b, sim):
            await client.post(f"/api/trials/{i}/cancel", headers=op)
        rows = await _wait_all_finished(api, [a, b, sim], 600, sample)
        assert [r["status"] for r in rows] == ["cancelled"] * 3, rows
        assert most["robot"] == 1 and robot.opened == 2
        frames = (await client.get(f"/api/trials/{a}/frames", headers=op)).json()
        assert frames  # recorded to disk and referenced like a simulated trial's


@ONLY_SQLITE
async def test_robot_trial_without_a_driver_fails_with_the_reason(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "data", db_url, backend="robot") as (app, client):
        api = await make_api(app, client)
        tid = (await client.post("/api/trials", json={"tier": 0}, headers=api.auth("operator"))).json()["id"]
        rows = await _wait_all_finished(api, [tid], 30, lambda: None)
        assert rows[0]["status"] == "failed" and "no robot is attached" in rows[0]["error"]
