"""The Reidemeister move (paper §IV-B): pinch both endpoints and pull them 1.2 m apart toward opposite ends of
the workspace, spreading the slack to reveal the knots."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from server.core import Arm, Grip, Pose
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import Grasp, NoGrasp
from server.sgtm.primitives.grasping import above, grasp, metres_per_px, path_ok, plan, px_along, release_all
from server.sgtm.primitives.types import Outcome, Primitive, PrimitiveOutcome, PrimitiveParams, Scene
from server.vision.percept import TraceResult


@dataclass
class ReidemeisterParams(PrimitiveParams):
    primitive: ClassVar[Primitive] = Primitive.REIDEMEISTER
    endpoints: tuple[tuple[float, float], tuple[float, float]]
    traces: tuple[TraceResult | None, TraceResult | None] = (None, None)

    def to_dict(self) -> dict[str, Any]:
        return {"endpoints": [[round(v, 1) for v in p] for p in self.endpoints]}


def _side_of(scene: Scene, px: tuple[float, float]) -> float:
    """The robot-frame y of the cable at a pixel (the image's u axis runs toward the robot's right)."""
    u, v = round(px[0]), round(px[1])
    h, w = scene.frame.depth.shape
    if 0 <= v < h and 0 <= u < w and scene.frame.depth[v, u] > 0:
        return float(scene.frame.points[v, u, 1])
    return -float(px[0])  # no depth there: the column orders the sides just as well


@dataclass
class ReidemeisterPlan:
    left: Grasp
    right: Grasp
    legs: dict[Arm, tuple[Pose, Pose, Pose]]  # lift, pull apart, lay down


def plan_reidemeister(ctx: TrialContext, scene: Scene, params: ReidemeisterParams) -> ReidemeisterPlan:
    """Both pinches, the left arm on the endpoint further left, and the pull's path checked end to end; raises
    ``NoGrasp`` when the arms cannot make them."""
    c = ctx.cfg.reidemeister
    gc = ctx.cfg.grasp
    inset = int(ctx.cfg.shake.endpoint_inset_m / metres_per_px(scene.frame))
    pxs = [px_along(t, e, inset, gc.trace_margin_px) for e, t in zip(params.endpoints, params.traces, strict=True)]
    order = sorted(range(2), key=lambda i: -_side_of(scene, pxs[i]))  # left first
    _, left = plan(ctx, scene, pxs[order[0]], arms=(Arm.LEFT,))
    _, right = plan(ctx, scene, pxs[order[1]], arms=(Arm.RIGHT,), avoid=(left.point,))
    y = min(c.separation_m / 2, c.y_limit_m)
    legs = {}
    for arm, g, side in ((Arm.LEFT, left, 1.0), (Arm.RIGHT, right, -1.0)):
        lift = Pose.top_down(above(g.point, c.lift_m), g.yaw)
        pull = Pose.top_down((c.x_m, side * y, c.lift_m))
        place = Pose.top_down((c.x_m, side * c.place_y_m, c.place_z_m))
        if not path_ok(ctx, arm, Pose.top_down(g.point, g.yaw), (lift, pull, place)):
            raise NoGrasp(
                f"the {arm.value} arm cannot pull its end from ({g.point[0]:.3f}, {g.point[1]:.3f}) m "
                "to the side of the workspace",
                unreachable=True,
            )
        legs[arm] = (lift, pull, place)
    return ReidemeisterPlan(left, right, legs)


async def execute_reidemeister(ctx: TrialContext, plan: ReidemeisterPlan) -> PrimitiveOutcome:
    """Pinch both endpoints and pull them ``separation_m`` apart toward opposite ends of the workspace."""
    c = ctx.cfg.reidemeister
    left, right, legs = plan.left, plan.right, plan.legs
    for arm, g in ((Arm.LEFT, left), (Arm.RIGHT, right)):
        if not await grasp(ctx, arm, g, Grip.PINCH):
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    await ctx.robot.move({a: legs[a][0] for a in Arm}, speed=c.speed_mps, force_limit=c.force_limit_n)
    res = await ctx.robot.move({a: legs[a][1] for a in Arm}, speed=c.speed_mps, force_limit=c.force_limit_n)
    st = await ctx.robot.state()
    apart = float(np.linalg.norm(np.subtract(st.poses[Arm.LEFT].position, st.poses[Arm.RIGHT].position)))
    # Lay the ends down inside the camera's view (1.2 m apart reaches past it).
    await ctx.robot.move({a: legs[a][2] for a in Arm}, speed=c.speed_mps, force_limit=c.force_limit_n)
    await release_all(ctx)
    return PrimitiveOutcome(
        Outcome.OK,
        {
            "grasps": [left.to_dict(), right.to_dict()],
            "pull_s": round(res.duration_s, 2),
            "pulled_apart_m": round(apart, 3),
            "stopped_by_force": res.stopped_by_force,
        },
    )
