"""The RAPID command server's host side against the fake controller and its emulated RAPID task."""

import asyncio

import numpy as np
import pytest

from server.core import Arm, Grip
from server.robot.faults import CommunicationTimeout, MotionSupervision, SafetyStop
from server.robot.loopback import serve
from server.robot.yumi.fake_rws import FakeRwsController, RapidServerEmulator
from server.robot.yumi.literals import JointTarget, RapidLiteralError, parse_value
from server.robot.yumi.mailbox import MailboxConfig, RapidMailbox, module_text, module_version
from server.robot.yumi.rws import RwsClient, RwsConfig

NICE = np.radians([-71.53, -62.91, 61.10, 17.98, 108.93, 75.66, 139.55])


@pytest.fixture
async def rig():
    controller = FakeRwsController()
    emulator = RapidServerEmulator(controller, time_scale=0.0)
    async with serve(controller.app) as url, RwsClient(RwsConfig(base_url=url, retry_backoff_s=0.001)) as rws:
        mailbox = RapidMailbox(rws, MailboxConfig(poll_s=0.005, state_check_s=0.02, ack_margin_s=0.5))
        await mailbox.install()
        yield controller, emulator, mailbox
        emulator.cancel_motions()


def _path(n: int, spread_deg: float = 10.0) -> np.ndarray:
    return NICE + np.radians(np.linspace(0.0, spread_deg, n))[:, None] * np.ones(7)


async def test_install_loads_the_shipped_module_once_into_both_tasks(rig):
    controller, _, mailbox = rig
    assert controller.state.modules == {"T_ROB_L": {"SGTM_Server"}, "T_ROB_R": {"SGTM_Server"}}
    assert controller.state.files["sgtm_server.mod"].decode() == module_text()
    assert controller.state.execution == "running" and controller.state.master is None
    assert mailbox.version == module_version(module_text()) == 3
    assert await mailbox.install() is False  # the right version is there: nothing reloaded
    assert sum(r.query.get("action") == "loadmod" for r in controller.requests) == 2


async def test_a_move_runs_once_and_leaves_the_arm_at_its_last_point(rig):
    controller, emulator, mailbox = rig
    q = _path(5)
    await mailbox.move({Arm.LEFT: q}, tcp_mps=0.2, wrist_rps=1.0, planned_s=1.0)
    assert emulator.commands == [("T_ROB_L", 1)]
    np.testing.assert_allclose(controller.state.joints["ROB_L"].to_urdf(), q[-1], atol=1e-5)
    traj = parse_value(controller.state.symbols[("T_ROB_L", "SGTM_Server", "traj")])
    assert isinstance(traj, list) and len(traj) == 64  # padded to the module's array
    zones = controller.state.symbols[("T_ROB_L", "SGTM_Server", "zn")]
    assert zones.count("FALSE,10") == 4 and zones.startswith("[[FALSE")  # blended corners, then fine
    assert controller.state.symbols[("T_ROB_L", "SGTM_Server", "ack_seq")] == "1"


async def test_two_arms_move_synchronised_and_long_paths_go_in_chunks(rig):
    controller, emulator, mailbox = rig
    await mailbox.move({Arm.LEFT: _path(100), Arm.RIGHT: _path(100, -5.0)}, 0.2, 1.0, planned_s=2.0)
    assert sorted(emulator.commands) == [("T_ROB_L", 2)] * 2 + [("T_ROB_R", 2)] * 2
    np.testing.assert_allclose(controller.state.joints["ROB_R"].to_urdf(), _path(100, -5.0)[-1], atol=1e-5)
    with pytest.raises(RapidLiteralError, match="same number of points"):
        await mailbox.move({Arm.LEFT: _path(3), Arm.RIGHT: _path(4)}, 0.2, 1.0, 1.0)
    with pytest.raises(RapidLiteralError, match="N x 7"):
        await mailbox.move({Arm.LEFT: np.zeros((3, 6))}, 0.2, 1.0, 1.0)


async def test_a_pending_command_is_awaited_never_sent_again(rig):
    controller, emulator, mailbox = rig
    sym = controller.state.symbols
    sym[("T_ROB_L", "SGTM_Server", "cmd_seq")] = "5"  # a command a crashed host sent, still running
    sym[("T_ROB_L", "SGTM_Server", "ack_seq")] = "4"

    async def finish_it():
        await asyncio.sleep(0.1)
        sym[("T_ROB_L", "SGTM_Server", "ack_seq")] = "5"

    done = asyncio.create_task(finish_it())
    await mailbox.move({Arm.LEFT: _path(2)}, 0.2, 1.0, planned_s=0.5)
    await done
    assert emulator.commands == [("T_ROB_L", 1)]  # only the new command ran
    assert sym[("T_ROB_L", "SGTM_Server", "ack_seq")] == "6"


async def test_motion_supervision_is_a_typed_fault(rig):
    controller, emulator, mailbox = rig
    emulator.faults.supervision_after_s = 0.01
    with pytest.raises(MotionSupervision, match="50204") as e:
        await mailbox.move({Arm.LEFT: _path(3)}, 0.2, 1.0, planned_s=1.0)
    assert e.value.code == 50204
    assert controller.state.elog[-1]["code"] == 50204


async def test_an_emergency_stop_mid_move_is_a_safety_stop_and_motors_stay_off(rig):
    controller, emulator, mailbox = rig
    emulator.faults.estop_after_s = 0.01
    with pytest.raises(SafetyStop, match="emergencystop"):
        await mailbox.move({Arm.LEFT: _path(3)}, 0.2, 1.0, planned_s=1.0)
    assert controller.state.ctrlstate == "emergencystop"
    assert not any(r.path == "/rw/panel/ctrlstate" and r.method == "POST" for r in controller.requests)


async def test_no_acknowledgement_in_time_is_a_communication_timeout(rig):
    _controller, emulator, mailbox = rig
    emulator.time_scale = 10.0  # a 1 s motion now takes 10 s
    with pytest.raises(CommunicationTimeout, match="acknowledgement"):
        await mailbox.move({Arm.LEFT: _path(2, 57.3)}, 0.2, 1.0, planned_s=0.1)


async def test_gripper_modes_map_to_smartgripper_commands_within_range(rig):
    _, emulator, mailbox = rig
    await mailbox.gripper(Arm.RIGHT, Grip.PINCH, width_mm=0.0, force_n=20.0)
    assert emulator.grips["T_ROB_R"] == (2, 0.0, 20.0)
    await mailbox.gripper(Arm.RIGHT, Grip.CAGE, width_mm=2.0, force_n=0.0)
    assert emulator.grips["T_ROB_R"] == (1, 2.0, 0.0)
    with pytest.raises(ValueError, match="outside 0–20"):
        await mailbox.gripper(Arm.LEFT, Grip.PINCH, width_mm=0.0, force_n=25.0)
    with pytest.raises(ValueError, match="outside 0–25"):
        await mailbox.gripper(Arm.LEFT, Grip.CAGE, width_mm=30.0, force_n=0.0)


async def test_heartbeats_reach_both_tasks(rig):
    controller, _, mailbox = rig
    await mailbox.beat()
    await mailbox.beat()
    for task in ("T_ROB_L", "T_ROB_R"):
        assert controller.state.symbols[(task, "SGTM_Server", "host_heartbeat")] == "2"


def test_joint_targets_written_are_what_the_arm_reads_back():
    assert JointTarget.parse(JointTarget.from_urdf(NICE).literal()).to_urdf() == pytest.approx(NICE, abs=1e-6)


async def test_each_task_has_its_own_mailbox(rig):
    controller, emulator, mailbox = rig  # the fake shares plain PERS between tasks, as RAPID does
    await mailbox.move({Arm.LEFT: _path(3)}, tcp_mps=0.2, wrist_rps=1.0, planned_s=1.0)
    sym = controller.state.symbols
    assert sym[("T_ROB_L", "SGTM_Server", "cmd_seq")] == "1"
    assert sym[("T_ROB_R", "SGTM_Server", "cmd_seq")] == "0"  # the right arm was not woken
    assert emulator.commands == [("T_ROB_L", 1)]
    assert sym[("T_ROB_R", "SGTM_Server", "sgtm_tasks")] == sym[("T_ROB_L", "SGTM_Server", "sgtm_tasks")]
