"""The simulated YuMi and PhoXi behind the async protocols: gated, time-scaled, off the event loop."""

import asyncio
import threading

import numpy as np
import pytest

from server.core import Arm, Grip, Pose
from server.robot.faults import CameraFault, Unreachable
from server.robot.protocols import BimanualRobot, DepthCamera, GroundTruthSource
from server.robot.sim_robot import SimCamera, SimGroundTruth, SimRobot, SimRobotConfig
from server.sim.world import World


@pytest.fixture
def robot():
    w = World()
    w.settle(0.3)
    r = SimRobot(w)
    yield r
    r.close()


def test_adapters_implement_the_protocols(robot):
    cam = SimCamera(robot)
    assert isinstance(robot, BimanualRobot)
    assert isinstance(cam, DepthCamera)
    assert isinstance(SimGroundTruth(robot, cam), GroundTruthSource)


def test_pose_quaternion_round_trip():
    for yaw in (-2.0, -0.3, 0.0, 1.2, 3.0):
        p = Pose.top_down((0.4, 0.1, 0.2), yaw)
        assert p.yaw == pytest.approx(yaw)
        assert np.linalg.norm(p.wxyz) == pytest.approx(1.0)


def test_unreachable_target_faults_before_moving(robot):
    before = robot.world.gripper_pose(Arm.LEFT).copy()
    with pytest.raises(Unreachable):
        asyncio.run(robot.move({Arm.LEFT: Pose.top_down((0.78, 0.1, 0.1))}))
    np.testing.assert_array_equal(robot.world.gripper_pose(Arm.LEFT), before)


def test_physics_runs_off_the_event_loop_and_time_advances_with_the_motion(robot):
    threads = set()
    advance = robot.world.advance

    def spy(duration_s, on_step=None):
        threads.add(threading.current_thread().name)
        return advance(duration_s, on_step)

    robot.world.advance = spy

    async def go():
        await robot.set_grip(Arm.LEFT, Grip.PINCH)  # closes on nothing: the cable is elsewhere
        t0 = (await robot.state()).time_s
        res = await robot.move({Arm.LEFT: Pose.top_down((0.4, 0.2, 0.2))}, speed=0.2)
        return t0, res, await robot.state()

    t0, res, st = asyncio.run(go())
    assert threads and threading.main_thread().name not in threads
    assert res.completed and st.time_s - t0 == pytest.approx(res.duration_s, rel=0.05)
    dist = np.linalg.norm(np.array([0.4, 0.2, 0.2]) - np.array([0.30, 0.35, 0.40]))
    assert res.duration_s >= dist / 0.2  # no faster than the speed limit
    np.testing.assert_allclose(st.poses[Arm.LEFT].position, (0.4, 0.2, 0.2), atol=3e-3)
    assert not st.holding[Arm.LEFT]  # an empty grasp holds nothing


def test_the_papers_shake_is_slowed_to_the_wrist_velocity_limit(robot):
    limit = robot.cfg.limits.wrist_speed_rps

    async def go():
        await robot.move({Arm.RIGHT: Pose.top_down((0.35, -0.2, 0.4))})
        return await robot.rotate_wrist(Arm.RIGHT, 1.0, 3, 1.5, radius_m=0.1)

    res = asyncio.run(go())
    f = res.detail["frequency_hz"]
    assert res.detail["clamped"] and f == pytest.approx(limit / (2 * np.pi), rel=1e-3) and f < 1.5
    assert res.duration_s >= 3 / f


def test_a_pinched_pull_stops_at_the_force_limit(robot):
    w = robot.world
    w.grasp(Arm.LEFT, Grip.PINCH, s=0.30)
    w.grasp(Arm.RIGHT, Grip.PINCH, s=0.35)
    # 0.07 m of cable between the jaws, pulled 0.5 m apart: the cable's load stops the motion.
    res = asyncio.run(
        robot.move(
            {Arm.LEFT: Pose.top_down((0.35, 0.25, 0.1)), Arm.RIGHT: Pose.top_down((0.35, -0.25, 0.1))},
            speed=0.1,
            force_limit=5.0,
        )
    )
    assert res.stopped_by_force and not res.completed
    assert max(res.peak_force_n.values()) > 5.0


def test_camera_exposes_only_while_still_and_takes_its_capture_time(robot):
    cam = SimCamera(robot)
    t0 = robot.time_s
    obs = asyncio.run(cam.capture())
    assert robot.time_s - t0 == pytest.approx(cam.cfg.capture_s, abs=1e-6)
    assert obs.depth.shape == (772, 1032) and obs.points.shape == (772, 1032, 3)
    assert (obs.depth > 0).mean() > 0.9
    robot.world.data.qvel[robot.world.grippers[Arm.LEFT].dof_adr[0]] = 0.5
    with pytest.raises(CameraFault, match="static"):
        asyncio.run(cam.capture())


def test_a_released_cable_falls_before_the_clock_only_shortcut_applies():
    """Opening the jaws on a lifted cable leaves it still for an instant but not at rest: the next free moves must
    simulate its fall (before the fix they skipped physics and the camera saw the cable still hanging)."""
    w = World()
    w.settle(0.5)
    w.grasp(Arm.LEFT, Grip.PINCH, s=0.3)
    w.move({Arm.LEFT: np.array([0.4, 0.2, 0.06])}, 0.3)
    w.settle(3.0)
    assert w.cable_speed() < 0.005  # held still, as a cable laid down by a Reidemeister move is
    r = SimRobot(w)

    async def go():
        await r.set_grip(Arm.LEFT, Grip.OPEN)
        await r.move({Arm.LEFT: Pose.top_down((0.4, 0.2, 0.35))})
        await r.home()
        await r.wait(1.0)

    try:
        assert w.cable_points()[:, 2].max() > 0.05
        asyncio.run(go())
        assert w.cable_points()[:, 2].max() < 0.015  # the cable lies on the table
        t = w.time
        asyncio.run(r.wait(2.0))  # now it rests: waiting only advances the clock
        assert w.time == t and r.time_s >= t + 2.0
    finally:
        r.close()


def _held_and_lifted(skip: bool) -> tuple[SimRobot, float]:
    w = World()
    w.settle(0.3)
    w.grasp(Arm.LEFT, Grip.PINCH, s=0.3)
    r = SimRobot(w, SimRobotConfig(skip_quiescent=skip))
    start = w.gripper_pose(Arm.LEFT)
    asyncio.run(r.move({Arm.LEFT: Pose.top_down((start[0], start[1] + 0.05, 0.03))}, speed=0.1))
    t = w.time
    asyncio.run(r.wait(4.0))
    return r, w.time - t


def test_a_wait_stops_simulating_once_a_held_cable_has_come_to_rest():
    """A settle with the jaws closed (tracing's 2 s after each pull, a re-grasp's settle on the table) simulates
    until the cable is at rest, then only advances the clock: the held cable ends where a fully simulated wait
    leaves it."""
    fast, simulated_fast = _held_and_lifted(skip=True)
    full, simulated_full = _held_and_lifted(skip=False)
    try:
        assert simulated_full == pytest.approx(4.0, abs=0.01)
        assert 0.1 <= simulated_fast < 3.0  # it simulated the cable coming to rest, and skipped the rest
        assert fast.time_s == pytest.approx(full.time_s, abs=0.01)
        gap = np.linalg.norm(fast.world.cable_points() - full.world.cable_points(), axis=1).max()
        assert gap < 0.003
    finally:
        fast.close()
        full.close()
