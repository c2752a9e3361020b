"""One SGTM trial: capture → perceive → the policy picks a primitive → it is planned → the robot executes it →
events, until the policy terminates, the time cap passes, faults pile up, nothing can be done, or the trial is
cancelled.

The same loop runs on the simulator and on hardware; the session's ground-truth side channel, when there is one,
adds a ``GroundTruth`` event after every action for scoring and never reaches the policy.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from server.core import Observation, TrialSpec
from server.robot.faults import RobotFault
from server.robot.session import RobotSession
from server.sgtm.config import SGTMConfig
from server.sgtm.context import CancelPoints, TimeBooks, TrialCancelled, TrialContext, TrialTimeout
from server.sgtm.events import (
    ActionFinished,
    ActionStarted,
    Fault,
    Perceived,
    PlanRefused,
    TrialEvent,
    TrialFinished,
    TrialStarted,
)
from server.sgtm.events import GroundTruth as GroundTruthEvent
from server.sgtm.failures import classify
from server.sgtm.metrics import TrialResult, compute
from server.sgtm.policy import Decision, Policy, PolicyInput, make_policy
from server.sgtm.primitives import PRIMITIVES, NoGrasp, Outcome, PrimitiveOutcome, Scene, plan_primitive
from server.vision import tracing
from server.vision.backends import make as make_perception
from server.vision.backends.base import PerceptionBackend
from server.vision.frame import Frame
from server.vision.percept import TraceResult

Sink = Callable[[TrialEvent, Observation | None], Awaitable[None]]


@dataclass
class TrialRun:
    result: TrialResult
    events: list[TrialEvent] = field(default_factory=list)


def scene_inputs(perception: PerceptionBackend, frame: Frame, max_traces: int = 4) -> tuple[Any, ...]:
    """Percept, cable mask, visual traces from the endpoints and a thinned list of cable pixels."""
    percept = perception.perceive(frame)
    mask = perception.mask(frame)
    traces: list[TraceResult | None] = []
    for ep in percept.endpoints[:max_traces]:
        try:
            traces.append(tracing.trace(mask, ep.px, perception.cfg.tracing))
        except ValueError:
            traces.append(None)
    vs, us = np.nonzero(mask)
    cable_px = np.column_stack([us, vs])[:: max(1, len(us) // 4000)].astype(np.float64)
    return percept, mask, traces, cable_px


class TrialLoop:
    """Runs one trial of ``spec`` on ``session`` and returns its scored result and full event list."""

    def __init__(
        self,
        spec: TrialSpec,
        session: RobotSession,
        *,
        cfg: SGTMConfig | None = None,
        perception: PerceptionBackend | None = None,
        policy: Policy | None = None,
        sink: Sink | None = None,
        cancel: asyncio.Event | None = None,
    ) -> None:
        self.spec = spec
        self.session = session
        self.cfg = cfg or SGTMConfig()
        self.perception = perception or make_perception(spec.perception)
        if self.perception.needs_ground_truth and session.truth is None:
            raise ValueError(f"the {self.perception.name!r} perception backend needs the simulator's ground truth")
        self.policy = policy or make_policy(spec.policy, np.random.default_rng([spec.seed, 1001]))
        self.sink = sink
        self.cancel = cancel or asyncio.Event()
        self.robot = session.robot
        self.truth = session.truth
        self.events: list[TrialEvent] = []
        self.cap_s = spec.time_cap_s if spec.time_cap_s is not None else self.cfg.caps.for_tier(spec.tier)
        self._t0 = 0.0
        self.ctx: TrialContext | None = None

    # ------------------------------------------------------------- events
    async def _clock(self) -> float:
        return (await self.robot.state()).time_s

    async def emit(self, ev: TrialEvent, obs: Observation | None = None) -> None:
        ev.seq = len(self.events)
        ev.t = round(float(await self._clock() - self._t0), 3)
        self.events.append(ev)
        if self.sink is not None:
            await self.sink(ev, obs)

    async def _snapshot(self, after: int) -> None:
        if self.truth is None:
            return
        s = await asyncio.to_thread(self.truth.snapshot)
        await self.emit(
            GroundTruthEvent(
                after_action=after,
                knot_type=s["knot_type"],
                n_knots=s["n_knots"],
                intervals=[list(i) for i in s["intervals"]],
                untangled=s["untangled"],
                knot_boxes_px=s["knot_boxes_px"],
                fraction_in_workspace=s["fraction_in_workspace"],
                fell_off_table=s["fell_off_table"],
            )
        )

    # --------------------------------------------------------------- loop
    async def _look(self, ctx: TrialContext) -> tuple[Scene, PolicyInput]:
        frame, obs = await ctx.observe("perceive")
        (percept, mask, traces, cable_px), dt = await ctx.compute(partial(scene_inputs, self.perception, frame))
        await self.emit(
            Perceived(
                frame_id=obs.frame_id,
                endpoints=[e.to_dict() for e in percept.endpoints],
                knots=[k.to_dict() for k in percept.knots],
                compute_s=round(dt, 4),
                traces=[t.to_dict() if t is not None else {} for t in traces],
            )
        )
        return Scene(frame, mask, tuple(e.px for e in percept.endpoints)), PolicyInput(percept, traces, cable_px)

    async def _execute(
        self, ctx: TrialContext, decision: Decision, plan: Any, index: int
    ) -> tuple[PrimitiveOutcome, bool]:
        """Run a planned primitive; returns its outcome and whether a robot fault happened."""
        prim = decision.primitive
        assert prim is not None
        t_action = await self._clock()
        try:
            return await PRIMITIVES[prim].execute(ctx, plan), False
        except RobotFault as f:
            await self.emit(Fault(kind=type(f).__name__, detail=str(f), primitive=prim))
            try:
                await self.robot.reset()
            except RobotFault as again:
                await self.emit(Fault(kind=type(again).__name__, detail=f"reset failed: {again}", primitive=prim))
                raise _ResetFailed() from again
            return PrimitiveOutcome(Outcome.FAULT, {"fault": type(f).__name__, "message": str(f)}), True
        except TrialTimeout:
            return PrimitiveOutcome(Outcome.TIMEOUT), False
        except TrialCancelled:
            await self.emit(
                ActionFinished(
                    index=index,
                    primitive=prim,
                    outcome=Outcome.CANCELLED.value,
                    duration_s=round(await self._clock() - t_action, 3),
                )
            )
            raise

    async def run(self) -> TrialRun:
        cfg = self.cfg
        self._t0 = await self._clock()
        ctx = TrialContext(
            CancelPoints(self.robot, self.cancel),
            self.session.camera,
            self.perception,
            cfg,
            self.emit,
            deadline_s=self._t0 + self.cap_s,
            truth=self.truth,
            cable_radius_m=self.session.cable_radius_m,
            cancel=self.cancel,
        )
        self.ctx = ctx
        pol = self.policy
        wall0 = time.perf_counter()
        await self.emit(
            TrialStarted(
                config={
                    **self.spec.to_dict(),
                    "policy": pol.name,
                    "perception": self.perception.name,
                    "tier": self.spec.tier,
                },
                start_state=self.session.start_state or {},
                cap_s=self.cap_s,
            )
        )
        await self._snapshot(-1)
        reason = "time_cap"
        index = 0
        faults_in_row = 0
        idle = 0
        try:
            while True:
                await ctx.check_time()
                t_cycle, books0 = await self._clock(), ctx.books.copy()
                inp, scene = None, None
                if pol.needs_observation():
                    scene, inp = await self._look(ctx)
                    if len(inp.cable_px) == 0:
                        reason = "cable_lost"
                        break
                decision, plan = await self._choose(ctx, scene, inp)
                if decision.terminate:
                    reason = "terminated"
                    break
                params = decision.params
                if plan is None or params is None:  # a plan is made only for a primitive's parameters
                    idle += 1
                    if idle >= cfg.max_idle_decisions:
                        reason = "stalled"  # nothing the arms can do on several frames in a row
                        break
                    continue
                idle = 0
                await self.emit(
                    ActionStarted(
                        index=index,
                        primitive=params.primitive,
                        params=params.to_dict(),
                        reason=decision.reason,
                        recovery=decision.recovery.value if decision.recovery else None,
                    )
                )
                t_action = await self._clock()
                outcome, faulted = await self._execute(ctx, decision, plan, index)
                faults_in_row = faults_in_row + 1 if faulted else 0
                now = await self._clock()
                await self.emit(
                    ActionFinished(
                        index=index,
                        primitive=params.primitive,
                        outcome=outcome.status.value,
                        duration_s=round(now - t_action, 3),
                        detail=outcome.detail,
                        timing=_timing(now - t_cycle, ctx.books.since(books0)),
                    )
                )
                pol.observe(params.primitive, outcome)
                await self._snapshot(index)
                index += 1
                if outcome.status is Outcome.TIMEOUT:
                    break
                if faults_in_row >= cfg.max_consecutive_faults:
                    reason = "faults"
                    break
        except TrialTimeout:
            reason = "time_cap"
        except TrialCancelled:
            reason = "cancelled"
        except _ResetFailed:
            reason = "faults"
        finally:
            await self.robot.stop()
        wall = time.perf_counter() - wall0
        finish = TrialFinished(reason=reason, result={}, safe_stop=True)
        finish.seq = len(self.events)
        finish.t = round(float(await self._clock() - self._t0), 3)
        self.events.append(finish)
        result = compute(self.events, self.spec.tier, reason, wall)
        result.failure_modes = classify(self.events, result) if self.truth is not None else []
        result.wall_profile = {
            **self.session.wall_profile(),
            "perception_s": round(ctx.books.perception_s, 2),
            "planning_s": round(ctx.books.planning_s, 2),
        }
        finish.result = result.to_dict()
        if self.sink is not None:
            await self.sink(finish, None)
        return TrialRun(result, self.events)

    async def _choose(
        self, ctx: TrialContext, scene: Scene | None, inp: PolicyInput | None
    ) -> tuple[Decision, object | None]:
        """The policy's next decision with its plan; refused plans are logged and the policy chooses again on
        the same frame. Returns (decision, None) when it chose nothing."""
        while True:
            decision = self.policy.decide(inp)
            if decision.terminate or decision.params is None:
                return decision, None
            try:
                return decision, await plan_primitive(ctx, scene, decision.params)
            except NoGrasp as e:
                outcome = Outcome.UNREACHABLE if e.unreachable else Outcome.NO_GRASP
                await self.emit(
                    PlanRefused(
                        primitive=decision.primitive,
                        params=decision.params.to_dict(),
                        outcome=outcome.value,
                        detail=str(e),
                    )
                )
                self.policy.refused(decision, outcome)


class _ResetFailed(Exception):
    """The robot could not be reset after a fault: the trial cannot go on."""


def _timing(cycle_s: float, books: TimeBooks) -> dict[str, float]:
    compute_s = books.perception_s + books.planning_s + books.capture_s
    return {
        "robot_s": round(max(cycle_s - compute_s, 0.0), 3),
        "capture_s": round(books.capture_s, 3),
        "perception_s": round(books.perception_s, 3),
        "planning_s": round(books.planning_s, 3),
    }


__all__ = ["Sink", "TrialLoop", "TrialRun", "scene_inputs"]
