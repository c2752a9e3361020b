"""Dual-cage separation (paper §IV-B): cage two points inside a knot and pull the arms slowly apart, as far as
they reach, wiggling the wrists 15 x 0.2 rad; stop and reset when the load passes the torque limit."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from server.core import Arm, Grip, Pose
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import Grasp, NoGrasp
from server.sgtm.primitives.grasping import above, grasp, plan, release_all
from server.sgtm.primitives.reidemeister import _side_of
from server.sgtm.primitives.types import Outcome, Primitive, PrimitiveOutcome, PrimitiveParams, Scene
from server.vision.percept import KnotDetection


@dataclass
class DualCageParams(PrimitiveParams):
    primitive: ClassVar[Primitive] = Primitive.DUAL_CAGE
    knot: KnotDetection

    def to_dict(self) -> dict[str, Any]:
        return {"knot": self.knot.to_dict()}


def wiggle(start: np.ndarray, end: np.ndarray, yaw: float, n: int, amp: float) -> list[Pose]:
    """Waypoints from start to end with the wrist turned ±amp, n times (15 x 0.2 rad in the paper)."""
    out = []
    for k in range(1, 2 * n + 1):
        u = k / (2 * n)
        out.append(Pose.top_down(start + u * (end - start), yaw + (amp if k % 2 else -amp) * (k < 2 * n)))
    return out


def _pull_direction(left: Grasp, right: Grasp, min_sideways: float) -> np.ndarray:
    """Along the line through the two cages, turned toward the robot's left-right axis until each arm pulls
    toward its own side of the body."""
    d: np.ndarray = left.point[:2] - right.point[:2]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    if d[1] < min_sideways:
        y = np.array([0.0, 1.0])
        d = y if d[1] < 0 else (d + y) / np.linalg.norm(d + y)
    return d


def _reach_along(
    ctx: TrialContext, arm: Arm, start: np.ndarray, direction: np.ndarray, yaw: float, longest: float
) -> float:
    """How far (up to ``longest``, in ``separation_step_m`` steps) the arm can pull along ``direction`` from
    ``start`` with every wiggle waypoint passing the gate."""
    c = ctx.cfg.dual_cage
    dist = longest
    while dist > 1e-9:
        end = start + dist * np.array([direction[0], direction[1], 0.0])
        if ctx.robot.can_reach(arm, Pose.top_down(end, yaw)) and all(
            ctx.robot.can_reach(arm, p) for p in wiggle(start, end, yaw, c.wiggles, c.wiggle_rad)
        ):
            return dist
        dist -= c.separation_step_m
    return 0.0


def _pulls(ctx: TrialContext, left: Grasp, right: Grasp) -> tuple[dict[Arm, list[Pose]], float]:
    """The wiggling pull paths: each arm pulls away from the other along the line through the cages, as far as
    kinematics allows (paper: "as far as kinematically feasible, approximately 1 m"), sharing the pull evenly
    where both arms have room and giving one arm's shortfall to the other."""
    c = ctx.cfg.dual_cage
    d = _pull_direction(left, right, c.min_sideways)
    z = max(left.point[2], right.point[2]) + c.lift_m
    starts = {Arm.LEFT: np.array([*left.point[:2], z]), Arm.RIGHT: np.array([*right.point[:2], z])}
    dirs = {Arm.LEFT: d, Arm.RIGHT: -d}
    yaws = {Arm.LEFT: left.yaw, Arm.RIGHT: right.yaw}
    room = {a: _reach_along(ctx, a, starts[a], dirs[a], yaws[a], c.separation_m) for a in Arm}
    half = c.separation_m / 2
    share = {}
    for a, b in ((Arm.LEFT, Arm.RIGHT), (Arm.RIGHT, Arm.LEFT)):
        share[a] = min(room[a], max(half, c.separation_m - min(room[b], half)))
    total = share[Arm.LEFT] + share[Arm.RIGHT]
    if total < c.min_separation_m - 1e-9:
        raise NoGrasp(
            f"the arms can pull the cages at ({left.point[0]:.3f}, {left.point[1]:.3f}) and "
            f"({right.point[0]:.3f}, {right.point[1]:.3f}) m only {total:.2f} m apart "
            f"(at least {c.min_separation_m:g} m needed)",
            unreachable=True,
        )
    paths = {
        a: wiggle(starts[a], starts[a] + share[a] * np.array([*dirs[a], 0.0]), yaws[a], c.wiggles, c.wiggle_rad)
        for a in Arm
    }
    return paths, total


@dataclass
class DualCagePlan:
    left: Grasp
    right: Grasp
    paths: dict[Arm, list[Pose]]  # the wiggling pulls
    separation_m: float  # how far the cages are pulled apart in all


def plan_dual_cage(ctx: TrialContext, scene: Scene, params: DualCageParams) -> DualCagePlan:
    """Cages at the knot's two pull points and the longest pull both arms can make; raises ``NoGrasp``."""
    p0, p1 = params.knot.pull_points
    if _side_of(scene, p0) < _side_of(scene, p1):
        p0, p1 = p1, p0  # the left arm takes the pull point further left
    _, left = plan(ctx, scene, p0, arms=(Arm.LEFT,))
    _, right = plan(ctx, scene, p1, arms=(Arm.RIGHT,), avoid=(left.point,))
    paths, sep = _pulls(ctx, left, right)
    return DualCagePlan(left, right, paths, sep)


async def execute_dual_cage(ctx: TrialContext, plan: DualCagePlan) -> PrimitiveOutcome:
    """Cage two points inside the knot and pull apart as far as reach allows while wiggling the wrists; stop and
    reset when the load passes the force limit (paper §IV-B)."""
    c = ctx.cfg.dual_cage
    left, right, paths, sep = plan.left, plan.right, plan.paths, plan.separation_m
    for arm, g in ((Arm.LEFT, left), (Arm.RIGHT, right)):
        if not await grasp(ctx, arm, g, Grip.CAGE):
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    lift = {
        Arm.LEFT: Pose.top_down(above(left.point, c.lift_m), left.yaw),
        Arm.RIGHT: Pose.top_down(above(right.point, c.lift_m), right.yaw),
    }
    await ctx.robot.move(lift, speed=c.speed_mps)
    res = await ctx.robot.move(paths, speed=c.speed_mps, force_limit=c.force_limit_n)
    await release_all(ctx)
    detail = {
        "grasps": [left.to_dict(), right.to_dict()],
        "separation_m": round(sep, 3),
        "peak_force_n": {a.value: round(f, 2) for a, f in res.peak_force_n.items()},
    }
    if res.stopped_by_force:
        return PrimitiveOutcome(Outcome.FORCE_STOP, detail)
    return PrimitiveOutcome(Outcome.OK, detail)
