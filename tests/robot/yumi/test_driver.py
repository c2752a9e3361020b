"""The YuMi driver behind ``BimanualRobot``, against the fake controller: gated motion, safety, faults, cancel."""

import asyncio

import numpy as np
import pytest

from server.core import Arm, Grip, Pose
from server.robot.faults import ControllerError, MotionSupervision, SafetyStop, Unreachable
from server.robot.loopback import serve
from server.robot.protocols import BimanualRobot
from server.robot.yumi.driver import YumiConfig, YumiRobot
from server.robot.yumi.fake_rws import FakeRwsController, RapidServerEmulator
from server.robot.yumi.kinematics import L_NICE_STATE, R_NICE_STATE
from server.robot.yumi.literals import JointTarget
from server.robot.yumi.mailbox import MailboxConfig
from server.robot.yumi.rws import RwsConfig


def _fake() -> tuple[FakeRwsController, RapidServerEmulator]:
    controller = FakeRwsController()
    controller.state.joints = {
        "ROB_L": JointTarget.from_urdf(L_NICE_STATE),
        "ROB_R": JointTarget.from_urdf(R_NICE_STATE),
    }
    return controller, RapidServerEmulator(controller, time_scale=0.0)


def _cfg(url: str) -> YumiConfig:
    return YumiConfig(
        rws=RwsConfig(base_url=url, retry_backoff_s=0.001),
        heartbeat_s=0.02,
        mailbox=MailboxConfig(poll_s=0.005, state_check_s=0.02, ack_margin_s=0.5, resubscribe_s=0.05),
    )


@pytest.fixture
async def rig():
    controller, emulator = _fake()
    async with serve(controller.app) as url, YumiRobot(_cfg(url)) as robot:
        yield controller, emulator, robot
        emulator.cancel_motions()


async def test_it_is_a_bimanual_robot_and_connecting_installs_the_server_and_beats(rig):
    controller, _, robot = rig
    assert isinstance(robot, BimanualRobot)
    assert controller.state.modules["T_ROB_L"] == {"SGTM_Server"}
    await asyncio.sleep(0.1)
    assert float(controller.state.symbols[("T_ROB_R", "SGTM_Server", "host_heartbeat")]) >= 2
    state = await robot.state()
    # the nice state's gripper base is at (0.5, 0.2, 0.256); the TCP is 132.5 mm below it
    np.testing.assert_allclose(state.poses[Arm.LEFT].position, (0.5, 0.2, 0.256 - 0.1325), atol=0.01)


@pytest.mark.parametrize(
    ("field", "value", "fix"), [("opmode", "MANR", "AUTO"), ("ctrlstate", "motoroff", "FlexPendant")]
)
async def test_preflight_refuses_a_controller_not_ready_and_never_switches_motors_on(field, value, fix):
    controller, _ = _fake()
    setattr(controller.state, field, value)
    async with serve(controller.app) as url:
        robot = YumiRobot(_cfg(url))
        with pytest.raises(SafetyStop, match=fix):
            await robot.connect()
        await robot.close()
    assert not any(r.path == "/rw/panel/ctrlstate" and r.method == "POST" for r in controller.requests)


async def test_a_gated_move_lands_where_asked(rig):
    _controller, emulator, robot = rig
    target = Pose.top_down((0.42, 0.18, 0.15), yaw=0.3)
    result = await robot.move({Arm.LEFT: target}, speed=0.2)
    assert result.completed and not result.stopped_by_force
    assert emulator.commands == [("T_ROB_L", 1)]
    np.testing.assert_allclose(result.final_poses[Arm.LEFT].position, target.position, atol=2e-3)
    await robot.move({Arm.LEFT: Pose.top_down((0.40, 0.2, 0.12)), Arm.RIGHT: Pose.top_down((0.40, -0.2, 0.12))})
    assert emulator.commands[1:] == [("T_ROB_L", 2), ("T_ROB_R", 2)] or emulator.commands[1:] == [
        ("T_ROB_R", 2),
        ("T_ROB_L", 2),
    ]


async def test_targets_outside_reach_or_box_are_refused_before_anything_is_sent_and_speed_is_capped(rig):
    controller, emulator, robot = rig
    with pytest.raises(Unreachable, match="safety box"):
        await robot.move({Arm.LEFT: Pose.top_down((0.70, 0.1, 0.1))})
    with pytest.raises(Unreachable):
        await robot.move({Arm.LEFT: Pose.top_down((0.3, -0.55, 0.1))})  # the left arm cannot cross that far
    assert emulator.commands == []
    capped = await robot.move({Arm.LEFT: Pose.top_down((0.4, 0.2, 0.15))}, speed=2.0)
    assert capped.detail["speed_capped_mps"] == 1.0  # the safety cap, whatever a primitive asks
    spd = controller.state.symbols[("T_ROB_L", "SGTM_Server", "spd")]
    assert spd.startswith("[[1000,")
    assert not robot.can_reach(Arm.LEFT, Pose.top_down((0.75, 0.1, 0.1)))
    assert robot.can_reach(Arm.LEFT, Pose.top_down((0.4, 0.2, 0.15)))


async def test_motion_supervision_is_the_force_limit_stop_or_a_fault(rig):
    _, emulator, robot = rig
    emulator.faults.supervision_after_s = 0.0
    result = await robot.move({Arm.LEFT: Pose.top_down((0.42, 0.2, 0.15))}, force_limit=5.0)
    assert result.stopped_by_force and not result.completed
    emulator.faults.supervision_after_s = 0.0
    with pytest.raises(MotionSupervision):
        await robot.move({Arm.LEFT: Pose.top_down((0.44, 0.2, 0.15))})


async def test_an_emergency_stop_is_a_safety_stop_and_reset_leaves_it_to_the_operator(rig):
    controller, emulator, robot = rig
    emulator.faults.estop_after_s = 0.0
    with pytest.raises(SafetyStop, match="emergencystop"):
        await robot.move({Arm.LEFT: Pose.top_down((0.42, 0.2, 0.15))})
    with pytest.raises(SafetyStop, match="never restarts motors"):
        await robot.reset()
    assert controller.state.ctrlstate == "emergencystop"
    assert not any(r.path == "/rw/panel/ctrlstate" and r.method == "POST" for r in controller.requests)


async def test_cancelling_a_motion_sends_rapid_a_quick_stop(rig):
    controller, emulator, robot = rig
    emulator.time_scale = 5.0
    task = asyncio.create_task(robot.move({Arm.LEFT: Pose.top_down((0.35, 0.3, 0.2))}, speed=0.1))
    while not emulator.commands:
        await asyncio.sleep(0.01)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    stops = [r for r in controller.requests if r.path == "/rw/rapid/execution" and r.query.get("action") == "stop"]
    assert stops and stops[-1].form["stopmode"] == "qstop"
    assert controller.state.execution == "stopped"


async def test_grips_shake_and_recovery(rig):
    controller, emulator, robot = rig
    await robot.set_grip(Arm.RIGHT, Grip.PINCH)
    assert emulator.grips["T_ROB_R"] == (2, 0.0, 20.0)
    await robot.set_grip(Arm.RIGHT, Grip.CAGE)
    assert emulator.grips["T_ROB_R"] == (1, 2.0, 0.0)
    await robot.move({Arm.LEFT: Pose.top_down((0.35, 0.2, 0.35))})
    shake = await robot.rotate_wrist(Arm.LEFT, amplitude_rad=1.0, cycles=3, frequency_hz=1.5, radius_m=0.05)
    assert shake.detail["clamped"] and shake.detail["frequency_hz"] < 1.5
    controller.state.execution = "stopped"
    await robot.reset()
    assert controller.state.execution == "running"
    assert emulator.grips["T_ROB_L"][0] == 0 and emulator.grips["T_ROB_R"][0] == 0
    np.testing.assert_allclose(controller.state.joints["ROB_L"].to_urdf(), L_NICE_STATE, atol=1e-5)


async def test_acknowledgements_are_pushed_and_a_dropped_socket_falls_back_to_polling(rig):
    controller, emulator, robot = rig
    watcher = robot.mailbox.watcher
    for _ in range(100):
        if watcher.live:
            break
        await asyncio.sleep(0.01)
    assert watcher.live

    def ack_reads() -> int:
        return sum(r.method == "GET" and r.path.endswith("/ack_seq") for r in controller.requests)

    def panel_reads() -> int:
        return sum(r.method == "GET" and r.path == "/rw/panel/ctrlstate" for r in controller.requests)

    before, panel_before = ack_reads(), panel_reads()
    emulator.time_scale = 0.05  # a motion that takes a while, so a polling driver would look at the panel
    await robot.move({Arm.LEFT: Pose.top_down((0.42, 0.2, 0.15))})
    assert ack_reads() - before <= 2  # the pending check, then the pushed event: no polling
    assert panel_reads() == panel_before  # the panel and RAPID states are pushed too
    emulator.time_scale = 0.0
    emulator.faults.estop_after_s = 0.0
    with pytest.raises(SafetyStop):  # seen from the pushed panel state
        await robot.move({Arm.LEFT: Pose.top_down((0.43, 0.2, 0.15))})
    controller.set_ctrlstate("motoron")  # the operator cleared the stop
    await robot.reset()
    sym = controller.state.symbols
    assert sym[("T_ROB_L", "SGTM_Server", "ack_seq")] == sym[("T_ROB_L", "SGTM_Server", "cmd_seq")]
    await controller.drop_websockets()
    await robot.move({Arm.LEFT: Pose.top_down((0.44, 0.2, 0.15))})  # completes by polling meanwhile
    for _ in range(300):
        if watcher.subscriptions == 2 and watcher.live:
            break
        await asyncio.sleep(0.01)
    assert watcher.subscriptions == 2 and watcher.live


async def test_a_guard_stop_and_a_singularity_stop_are_typed(rig):
    controller, emulator, robot = rig
    emulator.faults.singularity_after_s = 0.0
    with pytest.raises(ControllerError, match="singularity") as e:
        await robot.move({Arm.LEFT: Pose.top_down((0.42, 0.2, 0.15))})
    assert e.value.code == 50026 and not isinstance(e.value, MotionSupervision)
    await robot.reset()  # what the trial loop does after a fault: RAPID restarted, jaws open, home
    emulator.faults.guardstop_after_s = 0.0
    with pytest.raises(SafetyStop, match="guardstop"):
        await robot.move({Arm.LEFT: Pose.top_down((0.44, 0.2, 0.15))})
    assert controller.state.ctrlstate == "guardstop"


async def test_connecting_recovers_rapid_from_an_orphaned_command_or_a_silent_host():
    controller, emulator = _fake()
    async with serve(controller.app) as url:
        async with YumiRobot(_cfg(url)):
            pass  # installs the server
        sym = controller.state.symbols
        sym[("T_ROB_L", "SGTM_Server", "cmd_seq")] = "7"  # a command a crashed host left behind
        sym[("T_ROB_R", "SGTM_Server", "err_code")] = "-2"  # RAPID stopped the right arm: the host went silent
        stops_before = sum(r.query.get("action") == "stop" for r in controller.requests)
        async with YumiRobot(_cfg(url)) as robot:
            assert sym[("T_ROB_L", "SGTM_Server", "ack_seq")] == "7"  # discarded, never run
            assert sym[("T_ROB_R", "SGTM_Server", "err_code")] == "0"
            assert controller.state.execution == "running"
            assert sum(r.query.get("action") == "stop" for r in controller.requests) > stops_before
            assert emulator.commands == []
            await robot.move({Arm.LEFT: Pose.top_down((0.42, 0.2, 0.15))})
        emulator.cancel_motions()
