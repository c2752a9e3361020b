"""The simulated robot refuses moves the YuMi cannot make, with a typed fault, before the gripper moves."""

import numpy as np
import pytest

from server.core import Arm
from server.robot.faults import RobotFault, Unreachable
from server.robot.sim_reach import gated_move
from server.robot.yumi.gate import ReachGate
from server.sim.world import World


def test_unreachable_target_raises_and_the_gripper_stays_put():
    world = World()
    gate = ReachGate()
    before = world.gripper_pose(Arm.LEFT).copy()
    t0 = world.time
    with pytest.raises(Unreachable) as err:
        gated_move(gate, world, {Arm.LEFT: np.array([0.75, 0.1, 0.1])})
    assert err.value.failure_mode == "F"
    np.testing.assert_array_equal(world.gripper_pose(Arm.LEFT), before)
    assert world.time == t0


def test_reachable_move_runs_and_lands_on_target():
    world = World()
    gate = ReachGate()
    report = gated_move(
        gate, world, {Arm.LEFT: np.array([0.4, 0.25, 0.15, 0.3]), Arm.RIGHT: np.array([0.4, -0.25, 0.15])}
    )
    assert report.completed
    np.testing.assert_allclose(world.gripper_pose(Arm.LEFT)[:3], [0.4, 0.25, 0.15], atol=2e-3)


def test_a_path_through_the_unreachable_region_is_refused_even_if_both_ends_are_fine():
    world = World()
    gate = ReachGate()
    gated_move(gate, world, {Arm.LEFT: np.array([0.3, 0.45, 0.1])})
    # The left arm cannot cross far to the right side of the body.
    with pytest.raises(RobotFault):
        gated_move(gate, world, {Arm.LEFT: np.array([0.3, -0.55, 0.1])})
