"""The cable behaves like the paper's braided USB cable: knots hold, loops fall away, length holds."""

import numpy as np
import pytest

from server.core import Arm, Grip, Knot
from server.sim import probes, tiers, topology
from server.sim.world import World
from tests.sim import manipulation as m

pytestmark = pytest.mark.slow  # minutes of real physics: `make test` runs them, `make test-fast` does not

L = 2.7


@pytest.mark.parametrize("tightness", ["loose", "dense"])
@pytest.mark.parametrize("kind", ["overhand", "figure8"])
def test_knot_pulled_tight_by_its_ends_keeps_its_type(kind, tightness):
    state = tiers.generate(1, 0, knot=kind, tightness=tightness, position="center")
    world = state.world
    # Slowly at the end: pulled to 2.52 m (all the slack the knot leaves) at 0.2 m/s, the dense figure-eight of seed 0
    # slips through itself in the last 0.3 m (a dynamic tunnelling gap recorded in docs/benchmarks.md); with the last
    # 0.4 m at 0.1 m/s it holds (measured: all four cases, as with the whole pull at 0.1 m/s, in 60 % of its time).
    lengths = m.pull_ends_apart(world, separation=2.52, speed=0.4, slow=(0.4, 0.1))
    p = world.cable_points()
    assert np.linalg.norm(p[0] - p[-1]) >= 2.5
    assert topology.analyze(p).knot_type == Knot(kind).knot_type
    assert max(abs(x / L - 1) for x in lengths) < 0.01
    assert world.is_finite()


def test_dangled_loose_loops_fall_away():
    world = World()
    pts, (s0, s1) = m.curl_layout(world)
    world.set_cable(pts)
    world.settle(0.5)
    n = world.cable.n
    i, j = int(s0 * (n - 1)), int(s1 * (n - 1))
    assert topology.crossing_count(world.cable_points()[i : j + 1], [0, 0, 1]) == 1
    m.dangle(world, s0 - 0.06, s1 + 0.06, gap=0.4)
    hanging = world.cable_points()[i : j + 1]
    assert hanging[:, 2].min() > 0.03  # the loop is off the table
    assert probes.suspended_crossings(world, i, j) == 0


@pytest.mark.parametrize("seed", [0, 1])
def test_dangled_knots_stay(seed):
    state = tiers.generate(1, seed, tightness="loose", position="center")
    world = state.world
    a, b, kind = state.topology.intervals[0]
    m.dangle(world, max(0.0, a - 0.12), min(1.0, b + 0.12))
    after = topology.analyze(world.cable_points())
    # The knot stays. (A free tail may still thread a loose loop on the way up: a real new knot, failure mode A.)
    assert kind in [t for _, _, t in after.intervals]
    n = world.cable.n
    assert world.cable_points()[int(a * (n - 1)) : int(b * (n - 1)) + 1, 2].min() > 0.015  # hanging


def test_length_stays_within_one_percent_while_caged_pinched_pulled_and_shaken():
    world = World()
    world.settle(0.3)
    lengths = [m.length(world)]
    trace = m.cage_slide(world, 0.4)
    lengths.append(m.length(world))
    assert max(d for d, _, _ in trace) < world.cfg.gripper.ring_half_size_m  # caged the whole way
    # Pull against the pinch until the load reaches 8 N.
    pl, pr = world.gripper_pose(Arm.LEFT), world.gripper_pose(Arm.RIGHT)
    world.set_grip(Arm.RIGHT, Grip.PINCH)
    away = (pr - pl)[:3] / np.linalg.norm((pr - pl)[:3])
    report = world.move({Arm.RIGHT: pr[:3] + 1.5 * away}, 0.05, force_limit_n=8.0)
    assert report.stopped_by_force
    lengths.append(m.length(world))
    world.set_grip(Arm.RIGHT, Grip.OPEN)
    lengths += m.shake(world, Arm.LEFT)
    assert world.is_finite()
    assert max(abs(x / L - 1) for x in lengths) < 0.01, lengths


def test_save_and_restore_reproduce_the_run_exactly():
    world = World()
    world.settle(0.2)
    world.grasp(Arm.LEFT, Grip.PINCH, s=0.0)
    saved = world.save_state()

    def run() -> np.ndarray:
        world.move({Arm.LEFT: np.array([0.4, 0.1, 0.5, 1.5])}, 0.4)
        return world.cable_points().copy()

    first = run()
    t_first = world.time
    world.restore_state(saved)
    assert world.grips[Arm.LEFT] is Grip.PINCH
    second = run()
    assert world.time == t_first
    np.testing.assert_array_equal(first, second)


def test_restore_keeps_the_rods_frame_state():
    world = World()
    world.data.qpos[world.cable.twist_qpos_adr] = 0.3
    world.step(5)
    saved = world.save_state()
    world.step(50)
    after = world.data.qpos.copy()
    world.reset()
    world.restore_state(saved)
    world.step(50)
    np.testing.assert_array_equal(world.data.qpos, after)


def test_same_seed_gives_the_same_start_state():
    a = tiers.generate(1, 5)
    b = tiers.generate(1, 5)
    np.testing.assert_array_equal(a.points, b.points)


def test_sim_clock_advances_by_the_requested_time():
    world = World()
    t0 = world.time
    world.settle(0.5)
    assert world.time - t0 == pytest.approx(0.5, abs=world.cfg.timestep_s)
