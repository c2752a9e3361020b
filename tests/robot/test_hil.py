"""Hardware in the loop: an SGTM trial through RWS, the RAPID command server and GenICam against the simulated
cable, and a fault mid-trial that ends it safely."""

import asyncio
import subprocess
import sys

import pytest

from server.core import TrialSpec
from server.jobs.composition import run_on_session
from server.jobs.robot_backend import LabRobot
from server.robot.hil import hil_rig
from server.robot.lab_config import LabConfig
from server.robot.phoxi.camera import PhoXiCamera
from server.robot.phoxi.genicam import HarvestersBackend
from server.robot.session import RobotSession
from server.robot.yumi.driver import YumiConfig, YumiRobot
from server.robot.yumi.mailbox import MailboxConfig
from server.robot.yumi.rws import RwsConfig
from tests.helpers.api import make_api, running_app
from tests.helpers.db import ONLY_SQLITE

# the simulated world runs slower than real time: a motion's acknowledgement may take several times its plan
HIL_MAILBOX = MailboxConfig(ack_factor=10.0, ack_margin_s=30.0)

pytestmark = pytest.mark.slow


async def _trial(rig, spec: TrialSpec):
    robot = YumiRobot(YumiConfig(rws=RwsConfig(base_url=rig.url), mailbox=HIL_MAILBOX))
    camera = PhoXiCamera(HarvestersBackend("hil.cti", "PHOXI-FAKE-1", lambda: rig.harvester), rig.calibration)
    await robot.connect()
    await camera.connect()
    session = RobotSession(robot, camera, truth=rig.sim.truth)
    try:
        return (await run_on_session(spec, session)).result
    finally:
        await session.aclose()


async def test_a_short_trial_runs_through_the_wire_protocols():
    spec = TrialSpec(tier=0, seed=0, perception="classical", time_cap_s=10.0)
    async with hil_rig(spec) as rig:
        result = await _trial(rig, spec)
        kinds = {k for _, k in rig.emulator.commands}
    assert result.actions >= 1, result
    assert {1, 3} <= kinds or {2, 3} <= kinds  # trajectories and gripper commands reached RAPID
    assert rig.harvester.acquirer.triggers >= 1  # frames came through the GenICam backend
    assert rig.controller.challenges == 1


async def test_an_emergency_stop_mid_trial_ends_it_with_mode_f_and_a_safe_stop():
    spec = TrialSpec(tier=0, seed=0, perception="classical", time_cap_s=120.0)
    async with hil_rig(spec) as rig:
        rig.emulator.faults.estop_after_s = 0.0
        result = await _trial(rig, spec)
    assert "F" in result.failure_modes, result
    assert rig.controller.state.ctrlstate == "emergencystop"
    assert not any(r.path == "/rw/panel/ctrlstate" and r.method == "POST" for r in rig.controller.requests)


@ONLY_SQLITE
async def test_a_trial_launched_through_the_service_runs_on_sgtm_hil_serve(tmp_path, db_url):
    lab = tmp_path / "lab.toml"
    hil = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "hil", "serve", "--tier", "0", "--seed", "1", "--write-config", str(lab)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        for _ in range(1200):
            if lab.exists() and (tmp_path / "lab-calibration.json").exists():
                break
            assert hil.poll() is None, hil.stdout.read() if hil.stdout else ""
            await asyncio.sleep(0.1)
        robot = LabRobot(LabConfig.load(lab))
        async with running_app(tmp_path / "data", db_url, backend="robot", robot=robot) as (app, client):
            api = await make_api(app, client)
            body = {"tier": 0, "seed": 1, "time_cap_s": 10, "backend": "robot", "perception": "classical"}
            tid = (await client.post("/api/trials", json=body, headers=api.auth("operator"))).json()["id"]
            end = asyncio.get_running_loop().time() + 300
            while asyncio.get_running_loop().time() < end:
                row = (await client.get(f"/api/trials/{tid}", headers=api.auth("viewer"))).json()
                if row["status"] not in ("queued", "running"):
                    break
                await asyncio.sleep(0.5)
            assert row["status"] == "succeeded", row
            frames = (await client.get(f"/api/trials/{tid}/frames", headers=api.auth("viewer"))).json()
            assert frames  # captured through the remote PhoXi and recorded like a simulated trial's
    finally:
        hil.terminate()
        hil.wait(30)


class _RecordingRobot:
    """Stands in for the simulated robot: records each motion's arms."""

    def __init__(self) -> None:
        self.moves: list[set] = []

    async def move(self, paths, force_limit=None):
        from server.core import MotionResult

        self.moves.append(set(paths))
        return MotionResult(True, False, 0.1, {a: p[-1] for a, p in paths.items()})


@pytest.mark.parametrize("both", [True, False])
async def test_synchronised_halves_move_together_or_alone_when_the_other_never_comes(monkeypatch, both):
    import numpy as np

    from server.core import Arm
    from server.robot import hil
    from server.robot.yumi.kinematics import L_NICE_STATE, R_NICE_STATE
    from server.robot.yumi.literals import JointTarget

    monkeypatch.setattr(hil, "SYNC_WAIT_S", 0.2)
    robot = _RecordingRobot()
    world = hil.HilWorld(robot)
    left = [JointTarget.from_urdf(L_NICE_STATE)]
    right = [JointTarget.from_urdf(R_NICE_STATE)]
    halves = [world.move("T_ROB_L", left, 0.0, sync=True)]
    if both:
        halves.append(world.move("T_ROB_R", right, 0.0, sync=True))
    results = await asyncio.gather(*halves)
    assert all(code == 0 for code, _ in results)
    assert robot.moves == ([{Arm.LEFT, Arm.RIGHT}] if both else [{Arm.LEFT}])
    np.testing.assert_allclose(results[0][1].to_urdf(), L_NICE_STATE, atol=1e-6)
