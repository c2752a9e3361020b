"""One SGTM trial: capture → perceive → the policy picks a primitive → the primitive drives the robot → events,
until the policy terminates, the time cap passes, faults pile up, or the trial is cancelled.

The same loop runs on the simulator and on hardware; the ground-truth side channel, when given, adds a
``GroundTruth`` snapshot after every action for scoring and never reaches the policy.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from server.robot.faults import RobotFault
from server.robot.protocols import BimanualRobot, DepthCamera, GroundTruth
from server.robot.types import Observation
from server.sgtm.config import SGTMConfig
from server.sgtm.context import CancelPoints, TrialCancelled, TrialContext, TrialTimeout
from server.sgtm.events import (
    ActionFinished,
    ActionStarted,
    Fault,
    Perceived,
    TrialFinished,
    TrialStarted,
    _Event,
)
from server.sgtm.events import GroundTruth as GroundTruthEvent
from server.sgtm.failures import classify
from server.sgtm.metrics import TrialResult, compute
from server.sgtm.policy import Policy, PolicyInput, make_policy
from server.sgtm.primitives import PRIMITIVES, NoGrasp, Outcome, PrimitiveOutcome, Scene, release_all
from server.vision import tracing
from server.vision.backends.base import PerceptionBackend

Sink = Callable[[_Event, Observation | None], Awaitable[None]]


@dataclass(frozen=True)
class TrialSpec:
    """What a trial runs: the start state, the policy and the perception backend."""

    tier: int
    seed: int = 0
    knot: str | None = None
    tightness: str | None = None
    position: str | None = None
    separation: str | None = None
    policy: str = "sgtm1"
    perception: str = "classical"
    backend: str = "sim"
    time_cap_s: float | None = None  # None: the paper's cap for the tier

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class TrialRun:
    result: TrialResult
    events: list[_Event] = field(default_factory=list)


def _scene_inputs(perception: PerceptionBackend, frame) -> tuple:
    percept = perception.perceive(frame)
    mask = perception.mask(frame)
    traces = []
    for ep in percept.endpoints[:4]:
        try:
            traces.append(tracing.trace(mask, ep.px, perception.cfg.tracing))
        except ValueError:
            traces.append(None)
    vs, us = np.nonzero(mask)
    cable_px = np.column_stack([us, vs])[:: max(1, len(us) // 4000)].astype(np.float64)
    return percept, mask, traces, cable_px


async def run_trial(robot: BimanualRobot, camera: DepthCamera, perception: PerceptionBackend,
                    policy: Policy | str = "sgtm1", *, tier: int, cfg: SGTMConfig | None = None,
                    sink: Sink | None = None, truth: GroundTruth | None = None, seed: int = 0,
                    config: dict | None = None, start_state: dict | None = None, cap_s: float | None = None,
                    cancel: asyncio.Event | None = None, cable_radius_m: float = 0.0025) -> TrialRun:
    """Run one trial on the given backends and return its scored result and full event list."""
    cfg = cfg or SGTMConfig()
    rng = np.random.default_rng([seed, 1001])
    pol = make_policy(policy, rng) if isinstance(policy, str) else policy
    cap = cap_s if cap_s is not None else cfg.caps.for_tier(tier)
    events: list[_Event] = []
    t0 = (await robot.state()).time_s

    async def emit(ev: _Event, obs: Observation | None = None) -> None:
        ev.seq = len(events)
        ev.t = round(float((await robot.state()).time_s - t0), 3)
        events.append(ev)
        if sink is not None:
            await sink(ev, obs)

    async def snapshot(after: int) -> None:
        if truth is not None:
            s = await asyncio.to_thread(truth.snapshot)
            await emit(GroundTruthEvent(after_action=after, knot_type=s["knot_type"], n_knots=s["n_knots"],
                                        intervals=[list(i) for i in s["intervals"]], untangled=s["untangled"],
                                        knot_boxes_px=s["knot_boxes_px"],
                                        fraction_in_workspace=s["fraction_in_workspace"],
                                        fell_off_table=s["fell_off_table"]))

    cancel = cancel or asyncio.Event()
    ctx = TrialContext(CancelPoints(robot, cancel), camera, perception, cfg, emit, rng, deadline_s=t0 + cap,
                       truth=truth, cable_radius_m=cable_radius_m, needs_truth=perception.name == "oracle",
                       cancel=cancel)
    wall0 = time.perf_counter()
    await emit(TrialStarted(config={**(config or {}), "policy": pol.name, "perception": perception.name,
                                    "tier": tier}, start_state=start_state or {}, cap_s=cap))
    await snapshot(-1)
    reason = "time_cap"
    index = 0
    faults_in_row = 0
    try:
        while True:
            await ctx.check_time()
            inp, scene = None, None
            if pol.needs_observation():
                frame, obs = await ctx.observe("perceive")
                (percept, mask, traces, cable_px), dt = await ctx.compute(
                    lambda f=frame: _scene_inputs(perception, f))
                await emit(Perceived(frame_id=obs.frame_id, endpoints=[e.to_dict() for e in percept.endpoints],
                                     knots=[k.to_dict() for k in percept.knots], compute_s=round(dt, 4),
                                     traces=[t.to_dict() if t is not None else {} for t in traces]))
                scene = Scene(frame, mask, tuple(e.px for e in percept.endpoints))
                inp = PolicyInput(percept, traces, cable_px)
                if len(cable_px) == 0:
                    reason = "cable_lost"
                    break
            decision = pol.decide(inp)
            if decision.terminate:
                reason = "terminated"
                break
            if decision.primitive is None:
                continue
            params = decision.params
            await emit(ActionStarted(index=index, primitive=decision.primitive,
                                     params=params.to_dict() if hasattr(params, "to_dict") else {},
                                     reason=decision.reason))
            t_action = (await robot.state()).time_s
            timed_out = False
            try:
                outcome = await PRIMITIVES[decision.primitive](ctx, scene, params)
                faults_in_row = 0
            except RobotFault as f:
                faults_in_row += 1
                outcome = PrimitiveOutcome(Outcome.FAULT, {"fault": type(f).__name__, "message": str(f)})
                await emit(Fault(kind=type(f).__name__, detail=str(f), primitive=decision.primitive))
                try:
                    await robot.reset()
                except RobotFault as again:
                    await emit(Fault(kind=type(again).__name__, detail=f"reset failed: {again}",
                                     primitive=decision.primitive))
                    faults_in_row = cfg.max_consecutive_faults
            except NoGrasp as e:
                outcome = PrimitiveOutcome(Outcome.NO_GRASP, {"message": str(e)})
                await release_all(ctx)
            except TrialTimeout:
                outcome = PrimitiveOutcome(Outcome.TIMEOUT)
                timed_out = True
            except TrialCancelled:
                await emit(ActionFinished(index=index, primitive=decision.primitive,
                                          outcome=Outcome.CANCELLED.value,
                                          duration_s=round((await robot.state()).time_s - t_action, 3)))
                raise
            await emit(ActionFinished(index=index, primitive=decision.primitive, outcome=outcome.status.value,
                                      duration_s=round((await robot.state()).time_s - t_action, 3),
                                      detail=outcome.detail))
            pol.observe(decision.primitive, outcome)
            await snapshot(index)
            index += 1
            if timed_out:
                break
            if faults_in_row >= cfg.max_consecutive_faults:
                reason = "faults"
                break
    except TrialTimeout:
        reason = "time_cap"
    except TrialCancelled:
        reason = "cancelled"
    finally:
        await robot.stop()
    wall = time.perf_counter() - wall0
    finish = TrialFinished(reason=reason, result={}, safe_stop=True)
    await _append_final(events, finish, robot, t0)
    result = compute(events, tier, reason, wall)
    result.failure_modes = classify(events, result) if truth is not None else []
    finish.result = result.to_dict()
    if sink is not None:
        await sink(finish, None)
    return TrialRun(result, events)


async def _append_final(events: list[_Event], ev: _Event, robot: BimanualRobot, t0: float) -> None:
    ev.seq = len(events)
    ev.t = round(float((await robot.state()).time_s - t0), 3)
    events.append(ev)
