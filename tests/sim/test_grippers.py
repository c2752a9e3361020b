"""Pinch-cage grippers (paper §IV-A): cages slide, pinches hold, connectors jam, loads come from the cable."""

import numpy as np
import pytest

from server.core import Arm, Grip
from server.sim.world import GraspError, World
from tests.sim import manipulation as m


@pytest.fixture
def world() -> World:
    w = World()
    w.settle(0.3)
    return w


@pytest.mark.slow
def test_cage_slides_half_a_metre_along_a_lifted_cable_without_it_falling_out(world):
    trace = m.cage_slide(world, 0.5)
    dists = [d for d, _, _ in trace]
    advanced = (trace[-1][1] - trace[0][1]) * world.cfg.cable.spacing_m
    assert max(dists) < world.cfg.gripper.ring_half_size_m
    assert advanced > 0.45  # the cage travelled along the cable, not the cable with the cage
    assert world.gripper_pose(Arm.RIGHT)[2] > 0.4


@pytest.mark.slow
def test_pinch_holds_the_grasp_point_under_a_pull(world):
    world.grasp(Arm.LEFT, Grip.PINCH, s=0.5)
    world.grasp(Arm.RIGHT, Grip.PINCH, s=0.62)
    m.lift(world, 0.2)
    pl, pr = world.gripper_pose(Arm.LEFT), world.gripper_pose(Arm.RIGHT)
    away = (pr - pl)[:3] / np.linalg.norm((pr - pl)[:3])
    report = world.move({Arm.RIGHT: pr[:3] + 0.3 * away}, 0.05, force_limit_n=8.0)
    assert report.stopped_by_force and report.stopped_arm is Arm.RIGHT
    held = world.pinched_vertex(Arm.LEFT)
    slip = np.linalg.norm(world.cable_points()[held] - world.gripper_pose(Arm.LEFT)[:3])
    assert np.linalg.norm(world.gripper_load(Arm.LEFT)) > 6.0
    assert slip < 0.003


@pytest.mark.slow
def test_cable_end_reaching_a_cage_is_stopped_by_its_connector(world):
    # Trace toward the USB-A end: the plug must jam in the cage instead of slipping out.
    trace = m.cage_slide(world, 0.75, pinch_vertex=world.vertex_at(0.3), cage_offset=-8)
    dists = [d for d, _, _ in trace]
    end_index = trace[-1][1]
    assert max(dists) < world.cfg.gripper.ring_half_size_m  # never lost the cable
    assert end_index < 3  # the plug sits at the cage
    tcp = world.gripper_pose(Arm.RIGHT)[:3]
    assert np.linalg.norm(world.cable_points()[0] - tcp) < 0.04  # the end is carried along


@pytest.mark.slow
def test_gripper_load_is_the_weight_of_the_hanging_cable_not_actuator_effort(world):
    world.grasp(Arm.LEFT, Grip.PINCH, s=0.0)
    m.lift(world, 0.6)
    world.settle(1.5)
    p = world.cable_points()
    hanging = (p[:, 2] > 0.02).sum() / world.cable.n
    expected = 9.81 * (world.cfg.cable.mass_kg * hanging + world.cfg.cable.connectors[0].mass_kg)
    load = world.gripper_load(Arm.LEFT)
    assert load[2] < 0  # the cable pulls the gripper down
    assert np.linalg.norm(load) == pytest.approx(expected, rel=0.35)
    # An open gripper moving fast carries no load, however hard its actuators work.
    world.set_grip(Arm.LEFT, Grip.OPEN)
    world.move({Arm.RIGHT: np.array([0.3, -0.2, 0.2])}, 1.0)
    assert np.linalg.norm(world.gripper_load(Arm.RIGHT)) == 0.0


def test_grasping_thin_air_is_refused(world):
    world.move({Arm.LEFT: np.array([0.2, 0.5, 0.3])}, 0.5)
    with pytest.raises(GraspError, match="mm from the jaws"):
        world.set_grip(Arm.LEFT, Grip.CAGE)
    assert world.grips[Arm.LEFT] is Grip.OPEN


def test_grasp_by_arclength_and_by_nearest_point_reach_the_same_vertex(world):
    n = world.cable.n
    target = world.cable_points()[n // 2]
    world.grasp(Arm.LEFT, Grip.PINCH, point=target + np.array([0.004, 0.0, 0.01]))
    assert world.pinched_vertex(Arm.LEFT) == n // 2
    world.grasp(Arm.RIGHT, Grip.PINCH, s=0.75)
    assert world.pinched_vertex(Arm.RIGHT) == round(0.75 * (n - 1))
    with pytest.raises(ValueError):
        world.grasp(Arm.RIGHT, Grip.PINCH, s=1.5)
