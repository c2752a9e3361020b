"""Cable shaking (paper §IV-B): pinch a point, lift it 0.7 m, rotate the wrist 3 x 2 rad at 1.5 Hz on a 0.1 m
radius, and drop it, to uncover endpoints and loosen knots; also the generic recovery move."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from server.core import Arm, Grip, Pose
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import Grasp, NoGrasp
from server.sgtm.primitives.grasping import above, grasp, metres_per_px, path_ok, plan, px_along, release_all
from server.sgtm.primitives.types import Outcome, Primitive, PrimitiveOutcome, PrimitiveParams, Scene
from server.vision.percept import TraceResult


class ShakeSource(enum.StrEnum):
    """Where a shake grasps the cable (paper §IV-D)."""

    CENTROID = "centroid"  # no endpoint seen
    RANDOM = "random"  # no endpoint seen, and the last move was a shake
    ENDPOINT = "endpoint"  # exactly one endpoint seen
    KNOT = "knot"  # ours: a knot no dual-cage grasp reaches, carried to the middle of the workspace


@dataclass
class ShakeParams(PrimitiveParams):
    primitive: ClassVar[Primitive] = Primitive.SHAKE
    source: ShakeSource
    px: tuple[float, float]
    trace: TraceResult | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source.value, "px": [round(v, 1) for v in self.px]}


def _stations(ctx: TrialContext, arm: Arm) -> tuple[Pose, Pose]:
    c = ctx.cfg.shake
    side = 1.0 if arm is Arm.LEFT else -1.0
    return (
        Pose.top_down((c.station_xy_m[0], side * c.station_xy_m[1], c.lift_m), 0.0),
        Pose.top_down((c.drop_xy_m[0], -side * c.drop_xy_m[1], c.drop_z_m), 0.0),
    )


@dataclass
class ShakePlan:
    arm: Arm
    grasp: Grasp
    clear: Pose  # straight up from the grasp
    station: Pose  # where the wrist turns
    drop: Pose


def _candidate_pixels(ctx: TrialContext, scene: Scene, params: ShakeParams) -> list[tuple[float, float]]:
    """Where to try grasping, nearest the requested point first: along the visual trace from an endpoint (in
    from its plug), then cable pixels at growing distances from the point. A point the arms cannot reach is
    replaced by the nearest one they can: lifting it still drags the cable there toward the middle."""
    c = ctx.cfg.shake
    mpp = metres_per_px(scene.frame)
    margin = ctx.cfg.grasp.trace_margin_px
    out: list[tuple[float, float]] = []
    if params.source is ShakeSource.ENDPOINT:
        step = int(c.reach_step_m / mpp)
        inset = int(c.endpoint_inset_m / mpp)
        n = len(params.trace.path) if params.trace is not None else 0
        out += [px_along(params.trace, params.px, k, margin) for k in range(inset, max(n - margin, inset + 1), step)]
    else:
        out.append(params.px)
    vs, us = np.nonzero(scene.mask)
    if len(us):
        d = np.hypot(us - params.px[0], vs - params.px[1]) * mpp
        for r in np.arange(c.reach_step_m, c.reach_search_m + 1e-9, c.reach_step_m):
            k = int(np.argmin(np.abs(d - r)))
            out.append((float(us[k]), float(vs[k])))
    return out[: c.reach_tries]


def plan_shake(ctx: TrialContext, scene: Scene, params: ShakeParams) -> ShakePlan:
    """A pinch near the requested point that an arm can lift to its shaking station (the nearest reachable cable
    if the point itself is out of reach); raises ``NoGrasp``."""
    c = ctx.cfg.shake
    for px in _candidate_pixels(ctx, scene, params):
        # The arm on the grasp's side first: it lifts to the station on its own side.
        first = Arm.LEFT if px[0] < scene.frame.camera.cx else Arm.RIGHT
        for arm in (first, Arm.RIGHT if first is Arm.LEFT else Arm.LEFT):
            try:
                arm, g = plan(ctx, scene, px, arms=(arm,), wide=True)
            except NoGrasp:
                continue
            station, drop = _stations(ctx, arm)
            clear = Pose.top_down(above(g.point, c.clear_m), g.yaw)
            if path_ok(ctx, arm, Pose.top_down(g.point, g.yaw), (clear, station, drop)):
                return ShakePlan(arm, g, clear, station, drop)
    raise NoGrasp(
        f"neither arm can grasp and lift the cable near pixel ({params.px[0]:.0f}, {params.px[1]:.0f})",
        unreachable=True,
    )


async def execute_shake(ctx: TrialContext, plan: ShakePlan) -> PrimitiveOutcome:
    """Pinch, lift, rotate the wrist 3 x 2 rad at 1.5 Hz on a 0.1 m radius, drop (paper §IV-B)."""
    c = ctx.cfg.shake
    arm, g, clear, station, drop = plan.arm, plan.grasp, plan.clear, plan.station, plan.drop
    if not await grasp(ctx, arm, g, Grip.PINCH):
        await release_all(ctx)
        return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    await ctx.robot.move({arm: [clear, station]}, speed=c.lift_speed_mps)
    res = await ctx.robot.rotate_wrist(arm, c.amplitude_rad, c.cycles, c.frequency_hz, c.radius_m)
    await ctx.robot.move({arm: drop}, speed=c.lift_speed_mps)
    await release_all(ctx)
    return PrimitiveOutcome(Outcome.OK, {"arm": arm.value, "grasp": g.to_dict(), **res.detail})
