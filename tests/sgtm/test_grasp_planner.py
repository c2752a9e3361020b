"""The analytic grasp planner and the table re-grasp of physical tracing, on real rendered frames of a cable
laid along a known curve (measured along the curve, not across it)."""

import asyncio
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from server.core import Arm, Grip, Pose
from server.sgtm.grasp_planner import strand_arclength, strand_pixels
from server.sgtm.primitives import tracing
from server.sgtm.primitives.grasping import metres_per_px
from server.sim import curves
from server.sim.cable import CableConfig, resample_polyline
from server.sim.world import World, WorldConfig
from tests.sgtm.scenes import Bench

LENGTH_M = 1.2
# A stretch laid down bows sideways: 0.55 m of cable on a half circle whose ends are only 0.35 m apart.
BOW_FROM_M, BOW_M, RADIUS_M = 0.3, 0.55, 0.55 / np.pi


def _bowed_cable(world: World) -> tuple[np.ndarray, Callable[[float], np.ndarray]]:
    """A straight lead, a half circle bulging toward the robot's right, a straight tail; and a function from
    arclength to the point on it."""
    r = world.cfg.cable.radius_m
    lead = np.column_stack([np.full(60, 0.25), np.linspace(0.45, 0.15, 60), np.full(60, r)])
    centre = np.array([0.25 + RADIUS_M, 0.15])
    th = np.linspace(np.pi, 2 * np.pi, 120)[1:]
    bow = np.column_stack([centre[0] + RADIUS_M * np.cos(th), centre[1] + RADIUS_M * np.sin(th), np.full(len(th), r)])
    end = bow[-1]
    tail_m = LENGTH_M - BOW_FROM_M - BOW_M
    tail = np.column_stack([np.full(39, end[0]), np.linspace(end[1], end[1] + tail_m, 40)[1:], np.full(39, r)])
    poly = curves.concat(lead, bow, tail)

    def at(s: float) -> np.ndarray:
        seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        return np.array([np.interp(s, cum, poly[:, k]) for k in range(3)])

    return resample_polyline(poly, world.cfg.cable.n_vertices), at


@pytest.fixture(scope="module")
def bowed():
    world = World(WorldConfig(cable=CableConfig(length_m=LENGTH_M, n_vertices=91)))
    points, at = _bowed_cable(world)
    world.set_cable(points)
    world.settle(0.5)
    bench = Bench(world, perception="classical")
    scene, _, _ = bench.scene()
    yield bench, scene.frame, at
    bench.close()


def _px(frame, point: np.ndarray) -> tuple[int, int]:
    (u, v), _ = frame.camera.project(point)
    return round(float(u)), round(float(v))


def test_strand_arclength_measures_along_a_curve_not_across_it(bowed):
    bench, frame, at = bowed
    valid = bench.ctx.perception.mask(frame) & (frame.depth > 0)
    start = _px(frame, at(BOW_FROM_M))
    strand = strand_pixels(frame, valid, start, int(0.6 / metres_per_px(frame)), 0.002)
    along = strand_arclength(frame, strand, start)
    for s in (0.2, 0.4, 0.55):
        u, v = _px(frame, at(BOW_FROM_M + s))
        k = int(np.argmin(np.hypot(strand[:, 1] - u, strand[:, 0] - v)))
        chord = float(np.linalg.norm(at(BOW_FROM_M + s)[:2] - at(BOW_FROM_M)[:2]))
        # Pixel paths run a few percent long; the chord across the bow is far shorter than the cable.
        assert along[k] == pytest.approx(s, rel=0.08), (s, along[k], chord)


def test_table_regrasp_follows_a_bowed_stretch_to_the_cable_it_leaves_the_slider(bowed):
    """The held stretch laid down between the jaws bows far off the line between them (here 0.17 m, where a
    15 mm corridor along that line found no cable): the re-grasp follows the stretch itself."""
    bench, frame, at = bowed
    p_pos, s_pos = at(BOW_FROM_M), at(BOW_FROM_M + BOW_M)
    got = tracing._regrasp_target(bench.ctx, frame, Arm.RIGHT, s_pos, p_pos, held_m=BOW_M)
    assert got is not None
    g, left_to_slider = got
    want = bench.ctx.cfg.tracing.regrasp_m
    assert left_to_slider == pytest.approx(want, abs=0.04)
    # On the bow, about that much cable short of the sliding jaws.
    target = at(BOW_FROM_M + BOW_M - want)
    assert float(np.linalg.norm(g.point[:2] - target[:2])) < 0.05
    mid = at(BOW_FROM_M + BOW_M / 2)
    line = (s_pos[:2] - p_pos[:2]) / np.linalg.norm(s_pos[:2] - p_pos[:2])
    rel = mid[:2] - p_pos[:2]
    assert abs(rel[0] * line[1] - rel[1] * line[0]) > 0.15


def test_table_regrasp_is_not_misled_by_specks_of_cable_rising_to_the_released_jaws(bowed):
    """Tier 0 seed 7 and tier 1 seed 10 lost traces here: the gripper above the released jaws hides the cable
    under them, and one-pixel specks of the cable rising toward them, 6 cm up, lay nearer them than the laid
    stretch and used up the strands tried as the stretch. Specks above the table seed nothing, and the re-grasp
    is on the bow as without them."""
    bench, frame, at = bowed
    p_pos, s_pos = at(BOW_FROM_M), at(BOW_FROM_M + BOW_M)
    depth, points = frame.depth.copy(), frame.points.copy()
    u, v = _px(frame, p_pos)
    hidden = int(0.03 / metres_per_px(frame))  # the gripper's shadow round the released jaws
    vv, uu = np.ogrid[: depth.shape[0], : depth.shape[1]]
    under = np.hypot(uu - u, vv - v) < hidden
    depth[under], points[under] = 0.0, 0.0  # no depth there; the gray image still shows the cable
    hid = replace(frame, depth=depth.copy(), points=points.copy())
    clean = tracing._regrasp_target(bench.ctx, hid, Arm.RIGHT, s_pos, p_pos, held_m=BOW_M)
    assert clean is not None
    # more specks than tries, on the cable the gray image shows in the shadow, spread round the jaws
    cable = np.argwhere(under & bench.ctx.perception.mask(frame))
    for sv, su in cable[np.linspace(0, len(cable) - 1, bench.ctx.cfg.tracing.regrasp_seed_tries + 1).astype(int)]:
        points[sv, su] = (*frame.points[sv, su, :2], 0.06)
        depth[sv, su] = frame.camera.depth_of(points[sv, su])
    specked = replace(frame, depth=depth, points=points)
    got = tracing._regrasp_target(bench.ctx, specked, Arm.RIGHT, s_pos, p_pos, held_m=BOW_M)
    assert got is not None
    assert float(np.linalg.norm(got[0].point[:2] - clean[0].point[:2])) < 0.01


def test_table_regrasp_refuses_a_stretch_too_short_to_gain_room(bowed):
    bench, frame, at = bowed
    p_pos, s_pos = at(BOW_FROM_M), at(BOW_FROM_M + 0.12)
    assert tracing._regrasp_target(bench.ctx, frame, Arm.RIGHT, s_pos, p_pos, held_m=0.12) is None


def test_table_regrasp_lays_down_only_where_the_released_jaws_can_lift():
    """Tier 1 seed 0 faulted here: the left arm laid the stretch down at (0.408, 0.462) and, released, could not
    lift 5 cm (a singularity low and far out to its side). The spot chosen is one the arm lays down at and
    lifts from, on the simulated YuMi."""
    bench = Bench(World(WorldConfig()), perception="oracle")
    try:
        robot, arm = bench.robot, Arm.LEFT
        start = Pose.top_down(np.array([0.4084, 0.3118, 0.45]), -0.6)
        first = Pose.top_down(np.array([0.4084, 0.4618, 0.01]), -0.6)  # the first spot tried: swung 0.15 m
        assert robot.can_reach(arm, first, path_from=start)
        assert not robot.can_reach(arm, first.with_position(np.array([0.4084, 0.4618, 0.06])), path_from=first)
        spot = tracing._lay_down_spot(bench.ctx, arm, start, np.array([1.0, 0.0, 0.0]))
        assert spot is not None
        low, up = spot
        assert np.linalg.norm(np.asarray(low.position)[:2] - np.asarray(first.position)[:2]) > 0.1

        async def lay_down_and_lift() -> None:
            await robot.move({arm: start})
            await robot.move({arm: low})
            await robot.set_grip(arm, Grip.OPEN)
            await robot.move({arm: up})

        asyncio.run(lay_down_and_lift())  # raises a RobotFault if any path is refused
    finally:
        bench.close()
