"""Knot isolation (paper §IV-B): after tracing stops at a knot, the sliding arm lays the knot down on the table and
the other arm sweeps the traced slack aside, so the knot lies apart for the next knot detection."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from server.core import Arm, Grip, Pose
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import jaw_yaw
from server.sgtm.primitives.grasping import release_all
from server.sgtm.primitives.types import Outcome, Primitive, PrimitiveOutcome, PrimitiveParams, Scene


@dataclass
class IsolateParams(PrimitiveParams):
    primitive: ClassVar[Primitive] = Primitive.ISOLATE_KNOT
    slider: Arm
    puller: Arm

    def to_dict(self) -> dict[str, Any]:
        return {"slider": self.slider.value, "puller": self.puller.value}


def plan_isolation(ctx: TrialContext, scene: Scene | None, params: IsolateParams) -> IsolateParams:
    """Nothing to plan from a frame: the arms already hold the knot, and the sweep is fitted to their reach."""
    return params


async def execute_isolation(ctx: TrialContext, params: IsolateParams) -> PrimitiveOutcome:
    """The sliding arm deposits the knot it holds on the table; the other arm sweeps the traced slack aside (as far
    as it reaches, up to ``sweep_m``)."""
    c = ctx.cfg.isolation
    robot = ctx.robot
    st = await robot.state()
    front = np.asarray(st.poses[params.slider].position) - np.asarray(st.poses[params.puller].position)
    front[2] = 0.0
    front /= max(float(np.linalg.norm(front)), 1e-9)
    deposit = np.array([*c.deposit_xy_m, c.deposit_z_m])
    yaw = jaw_yaw(front)
    behind = Pose.top_down(deposit - c.puller_gap_m * front, yaw)
    await robot.move({params.slider: Pose.top_down(deposit, yaw), params.puller: behind}, speed=c.speed_mps)
    await robot.set_grip(params.slider, Grip.OPEN)
    for k in range(c.sweep_tries):
        sweep = c.sweep_m * (1 - k / c.sweep_tries)
        end = Pose.top_down(deposit - (c.puller_gap_m + sweep) * front, yaw)
        if robot.can_reach(params.puller, end, path_from=behind):
            await robot.move({params.puller: end}, speed=c.speed_mps)
            break
    await release_all(ctx)
    return PrimitiveOutcome(Outcome.OK, {"deposit": [round(v, 3) for v in deposit]})
