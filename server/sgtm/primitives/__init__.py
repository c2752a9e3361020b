"""The five SGTM manipulation primitives (paper §IV-B), on the robot protocol only, so they run unchanged on the
simulator and the YuMi. Each is a planner and an executor: ``plan(ctx, scene, params)`` works out every grasp and
motion from the frame and the arms' kinematics (and raises ``NoGrasp`` when they cannot be made, so a primitive
the robot cannot do is refused before it moves); ``await execute(ctx, plan)`` drives the robot and returns a
``PrimitiveOutcome``. Parameters live in ``SGTMConfig``.

Physical tracing captures after every segment and asks the stop condition; everything else is open loop, as in
the paper.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from server.core import Arm, Grip
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import NoGrasp
from server.sgtm.primitives.dual_cage import DualCageParams, execute_dual_cage, plan_dual_cage
from server.sgtm.primitives.grasping import grasp, release_all
from server.sgtm.primitives.isolation import IsolateParams, execute_isolation, plan_isolation
from server.sgtm.primitives.reidemeister import ReidemeisterParams, execute_reidemeister, plan_reidemeister
from server.sgtm.primitives.shake import ShakeParams, ShakeSource, execute_shake, plan_shake
from server.sgtm.primitives.tracing import TraceParams, execute_trace, plan_trace
from server.sgtm.primitives.types import (
    FAILED,
    Outcome,
    Primitive,
    PrimitiveOutcome,
    PrimitiveParams,
    Scene,
)


@dataclass(frozen=True)
class PrimitiveSpec:
    plan: Callable[[TrialContext, Any, Any], Any]  # (ctx, the scene, or None for shake, its params) -> a plan
    execute: Callable[[TrialContext, Any], Awaitable[PrimitiveOutcome]]


PRIMITIVES: dict[Primitive, PrimitiveSpec] = {
    Primitive.REIDEMEISTER: PrimitiveSpec(plan_reidemeister, execute_reidemeister),
    Primitive.SHAKE: PrimitiveSpec(plan_shake, execute_shake),
    Primitive.PHYSICAL_TRACE: PrimitiveSpec(plan_trace, execute_trace),
    Primitive.ISOLATE_KNOT: PrimitiveSpec(plan_isolation, execute_isolation),
    Primitive.DUAL_CAGE: PrimitiveSpec(plan_dual_cage, execute_dual_cage),
}


async def plan_primitive(ctx: TrialContext, scene: Scene | None, params: PrimitiveParams) -> Any:
    """Plan on the parameters' primitive, off the event loop (booked as planning time); raises ``NoGrasp``."""
    spec = PRIMITIVES[params.primitive]
    plan, _ = await ctx.compute(lambda: spec.plan(ctx, scene, params), kind="planning")
    return plan


async def run_primitive(ctx: TrialContext, scene: Scene | None, params: PrimitiveParams) -> PrimitiveOutcome:
    """Plan, then execute (raises ``NoGrasp`` if the plan is refused)."""
    plan = await plan_primitive(ctx, scene, params)
    return await PRIMITIVES[params.primitive].execute(ctx, plan)


__all__ = [
    "FAILED",
    "PRIMITIVES",
    "Arm",
    "DualCageParams",
    "Grip",
    "IsolateParams",
    "NoGrasp",
    "Outcome",
    "Primitive",
    "PrimitiveOutcome",
    "PrimitiveParams",
    "PrimitiveSpec",
    "ReidemeisterParams",
    "Scene",
    "ShakeParams",
    "ShakeSource",
    "TraceParams",
    "grasp",
    "plan_primitive",
    "release_all",
    "run_primitive",
]
