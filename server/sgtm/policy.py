"""SGTM as a small explicit state machine (paper §IV-D and its algorithm figure), registered by name.

Each iteration has two phases. Active knot perception: both endpoints seen (and graspable) → Reidemeister move;
none → shake from the cable's centroid (from a random cable point if the previous move was a shake); exactly one →
shake from it, unless the previous move was a shake. Knot untangling: knots seen → dual-cage separation on the knot
closest to an endpoint (by visual tracing); none → physical tracing, which terminates at the far endpoint or stops
at a knot, isolates it and returns to knot detection. Shaking is the recovery move after a failed primitive.

Primitives plan before they move. A plan the arms cannot make is refused without moving (``refused``), and the
policy picks the next choice on the same frame: the next knot or endpoint, and failing those a shake, which
carries what it grasps to the middle of the workspace (ours; the paper's primitives failed and then shook).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from server.core import Arm
from server.sgtm.primitives import (
    FAILED,
    DualCageParams,
    IsolateParams,
    Outcome,
    Primitive,
    PrimitiveOutcome,
    PrimitiveParams,
    ReidemeisterParams,
    ShakeParams,
    ShakeSource,
    TraceParams,
)
from server.vision.percept import KnotDetection, Percept, TraceResult


class Phase(enum.StrEnum):
    PERCEPTION = "active_knot_perception"
    UNTANGLING = "knot_untangling"
    ISOLATION = "knot_isolation"  # tracing stopped at a knot; the arms still hold it
    DONE = "done"


class RecoveryCause(enum.StrEnum):
    """Why a recovery shake was made: the failure it answers."""

    NO_GRASP = "no_grasp"  # the planner found no grasp
    UNREACHABLE = "unreachable"  # the planned grasps or motions were outside the arms' reach
    GRASP_MISSED = "grasp_missed"  # the jaws closed on nothing
    FAULT = "fault"  # a robot fault
    OTHER = "other"

    @classmethod
    def of(cls, outcome: Outcome) -> RecoveryCause:
        return {
            Outcome.NO_GRASP: cls.NO_GRASP,
            Outcome.UNREACHABLE: cls.UNREACHABLE,
            Outcome.GRASP_MISSED: cls.GRASP_MISSED,
            Outcome.FAULT: cls.FAULT,
        }.get(outcome, cls.OTHER)


@dataclass
class Decision:
    """What to do next: a primitive's parameters, nothing this round (``params`` None), or terminate."""

    params: PrimitiveParams | None = None
    reason: str = ""
    terminate: bool = False
    recovery: RecoveryCause | None = None  # set on a recovery move: the failure it answers

    @property
    def primitive(self) -> Primitive | None:
        return self.params.primitive if self.params is not None else None


@dataclass
class PolicyInput:
    """What the policy may look at: the percept of the latest frame, visual traces from its endpoints, the cable
    mask's pixels (for centroid and random shake points)."""

    percept: Percept
    traces: list[TraceResult | None]
    cable_px: np.ndarray  # K x 2 (u, v)


class Policy(ABC):
    """A policy variant: picks the next primitive from the latest percept and learns from each outcome."""

    name = "base"

    def needs_observation(self) -> bool:
        """Whether the next decision needs a fresh capture (not while the arms hold the cable)."""
        return True

    @abstractmethod
    def decide(self, inp: PolicyInput | None) -> Decision:
        """The next action, from the latest percept (None when no capture was needed)."""

    @abstractmethod
    def observe(self, primitive: Primitive, outcome: PrimitiveOutcome) -> None:
        """Update the state machine with an executed primitive's outcome."""

    def refused(self, decision: Decision, outcome: Outcome) -> None:
        """The decision's plan was refused before the robot moved (``NO_GRASP`` or ``UNREACHABLE``); the next
        ``decide`` on the same input should choose differently. By default: treat it as a failure."""
        if decision.primitive is not None:
            self.observe(decision.primitive, PrimitiveOutcome(outcome))


def box_entry_index(path: np.ndarray, box: tuple[float, float, float, float], margin: float = 0.0) -> int | None:
    """Index of the first traced pixel inside the box, or None."""
    if len(path) == 0:
        return None
    u, v = path[:, 0], path[:, 1]
    inside = (u >= box[0] - margin) & (u <= box[2] + margin) & (v >= box[1] - margin) & (v <= box[3] + margin)
    hit = np.flatnonzero(inside)
    return int(hit[0]) if len(hit) else None


def knots_by_closeness(
    percept: Percept, traces: list[TraceResult | None], margin_px: float = 20.0
) -> list[tuple[KnotDetection, str]]:
    """Knots from the one closest to an endpoint: first those a visual trace from an endpoint runs into (sooner
    first), then by image distance to the nearest endpoint, then by confidence; each with the reason."""
    reached: dict[int, tuple[float, str]] = {}
    for ep, tr in zip(percept.endpoints, traces, strict=False):
        if tr is None:
            continue
        for i, k in enumerate(percept.knots):
            idx = box_entry_index(tr.path, k.box, margin_px)
            if idx is None:
                # The trace stops at the first crossing, usually the knot's edge: measure to where it stopped.
                gap = float(np.linalg.norm(k.center - np.asarray(tr.stop_px)))
                half = 0.5 * max(k.box[2] - k.box[0], k.box[3] - k.box[1])
                if gap > half + margin_px:
                    continue
                idx = len(tr.path)
            if i not in reached or idx < reached[i][0]:
                reached[i] = (idx, f"visual trace from endpoint ({ep.px[0]:.0f}, {ep.px[1]:.0f}) reaches it")
    eps = np.array([e.px for e in percept.endpoints]).reshape(-1, 2)

    def key(i: int) -> tuple[float, ...]:
        if i in reached:
            return (0, reached[i][0])
        if len(eps):
            return (1, float(np.linalg.norm(eps - percept.knots[i].center, axis=1).min()))
        return (2, -percept.knots[i].score)

    out = []
    for i in sorted(range(len(percept.knots)), key=key):
        if i in reached:
            why = reached[i][1]
        elif len(eps):
            why = "nearest knot to an endpoint in the image (no trace reached a box)"
        else:
            why = "most confident knot (no endpoints)"
        out.append((percept.knots[i], why))
    return out


def closest_knot(
    percept: Percept, traces: list[TraceResult | None], margin_px: float = 20.0
) -> tuple[KnotDetection, str]:
    """The knot closest to an endpoint (the first of ``knots_by_closeness``)."""
    return knots_by_closeness(percept, traces, margin_px)[0]


@dataclass
class SGTM1(Policy):
    """The paper's algorithm."""

    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    phase: Phase = Phase.PERCEPTION
    last_primitive: Primitive | None = None
    recover: RecoveryCause | None = None
    holding: IsolateParams | None = None
    max_refusals: int = 6  # ours: plans refused on one frame before the policy waits for the next frame
    name = "sgtm1"
    _input: PolicyInput | None = None
    _refused: list[PrimitiveParams] = field(default_factory=list)
    _entry_phase: Phase = Phase.PERCEPTION

    def needs_observation(self) -> bool:
        return self.phase is not Phase.ISOLATION and self.phase is not Phase.DONE

    # ---------------------------------------------------------------- choices
    def _was_refused(self, params: PrimitiveParams) -> bool:
        return any(type(r) is type(params) and r.to_dict() == params.to_dict() for r in self._refused)

    def _shake_at(
        self,
        inp: PolicyInput,
        source: ShakeSource,
        px: np.ndarray | Sequence[float] | None = None,
        trace: TraceResult | None = None,
    ) -> ShakeParams:
        cable = inp.cable_px
        if px is None:
            if source is ShakeSource.CENTROID:
                c = cable.mean(axis=0)
                px = cable[int(np.argmin(np.linalg.norm(cable - c, axis=1)))]
            else:
                px = cable[int(self.rng.integers(len(cable)))]
        return ShakeParams(source, (float(px[0]), float(px[1])), trace)

    def _first(self, options: list[tuple[PrimitiveParams, str]]) -> tuple[PrimitiveParams, str] | None:
        return next(((p, why) for p, why in options if not self._was_refused(p)), None)

    def _fallback_shakes(self, inp: PolicyInput, source: ShakeSource) -> list[tuple[PrimitiveParams, str]]:
        """Shakes from the centroid or a random point; random points keep coming while they are refused."""
        first = self._shake_at(inp, source)
        rest = [self._shake_at(inp, ShakeSource.RANDOM) for _ in range(self.max_refusals)]
        label = {
            ShakeSource.CENTROID: "shake from the cable's centroid",
            ShakeSource.RANDOM: "shake from a random point",
        }
        options: list[tuple[PrimitiveParams, str]] = [(first, label[source])]
        return options + [(p, label[ShakeSource.RANDOM]) for p in rest]

    def _endpoint_order(self, inp: PolicyInput) -> list[int]:
        """Endpoints to trace from: confident ones first, then the one whose visual trace skips the most cable."""
        eps = inp.percept.endpoints

        def skipped(i: int) -> int:
            t = inp.traces[i] if i < len(inp.traces) else None
            return len(t.path) if t is not None else 0

        return sorted(range(len(eps)), key=lambda i: (-round(eps[i].score, 1), -skipped(i)))

    def _perception_options(self, inp: PolicyInput) -> list[tuple[PrimitiveParams, str]]:
        eps = inp.percept.endpoints
        tr = inp.traces
        opts: list[tuple[PrimitiveParams, str]] = []
        if len(eps) >= 2:
            top = sorted(range(len(eps)), key=lambda i: -eps[i].score)[:2]
            opts.append(
                (
                    ReidemeisterParams(
                        (eps[top[0]].px, eps[top[1]].px),
                        (tr[top[0]] if top[0] < len(tr) else None, tr[top[1]] if top[1] < len(tr) else None),
                    ),
                    "both endpoints visible",
                )
            )
        if eps and (len(eps) >= 2 or self.last_primitive != Primitive.SHAKE):
            # One endpoint (or both, but not both graspable): shake from one (paper: one endpoint visible).
            why = "one endpoint visible" if len(eps) == 1 else "both endpoints visible, but not both graspable"
            opts += [
                (self._shake_at(inp, ShakeSource.ENDPOINT, eps[i].px, tr[i] if i < len(tr) else None), why)
                for i in self._endpoint_order(inp)
            ]
            if len(eps) == 1:
                return opts
        if not eps:
            source = ShakeSource.RANDOM if self.last_primitive == Primitive.SHAKE else ShakeSource.CENTROID
            return self._fallback_shakes(inp, source)
        return opts

    def _untangling_options(self, inp: PolicyInput) -> list[tuple[PrimitiveParams, str]]:
        eps = inp.percept.endpoints
        opts: list[tuple[PrimitiveParams, str]] = []
        if inp.percept.knots:
            opts += [(DualCageParams(k), why) for k, why in knots_by_closeness(inp.percept, inp.traces)]
            # A knot the arms cannot reach: shake from it, which lays it down near the middle of the workspace.
            opts += [
                (self._shake_at(inp, ShakeSource.KNOT, k.center), "no reachable knot: bring it into reach")
                for k, _ in knots_by_closeness(inp.percept, inp.traces)
            ]
        elif eps:
            order = self._endpoint_order(inp)
            trace = [inp.traces[i] if i < len(inp.traces) else None for i in range(len(eps))]
            opts += [(TraceParams(eps[i].px, trace[i]), "no knots detected") for i in order]
            opts += [
                (
                    self._shake_at(inp, ShakeSource.ENDPOINT, eps[i].px, trace[i]),
                    "no endpoint to trace from is reachable: bring one into reach",
                )
                for i in order
            ]
        else:
            return []
        return opts + self._fallback_shakes(inp, ShakeSource.CENTROID)

    # ---------------------------------------------------------------- decide
    def decide(self, inp: PolicyInput | None) -> Decision:
        if self.phase is Phase.DONE:
            return Decision(None, terminate=True, reason="the cable was traced end to end")
        if self.phase is Phase.ISOLATION:
            assert self.holding is not None
            return Decision(self.holding, "physical tracing stopped at a knot")
        assert inp is not None
        if inp is not self._input:
            self._input, self._refused, self._entry_phase = inp, [], self.phase
        if len(inp.cable_px) == 0:
            return Decision(None, reason="no cable in view")
        if len(self._refused) >= self.max_refusals:
            self.phase = self._entry_phase
            return Decision(None, reason=f"{len(self._refused)} plans refused on this frame")
        if self.recover is not None:
            source = ShakeSource.RANDOM if self.last_primitive == Primitive.SHAKE else ShakeSource.CENTROID
            choice = self._first(self._fallback_shakes(inp, source))
            if choice is not None:
                self.phase = Phase.UNTANGLING  # knot detection after the recovery
                return Decision(
                    choice[0], f"recovery after a failed {self.last_primitive}: {choice[1]}", recovery=self.recover
                )
        phase = self._entry_phase
        if phase is Phase.PERCEPTION:
            choice = self._first(self._perception_options(inp))
            if choice is not None:
                self.phase = Phase.UNTANGLING
                return Decision(*choice)
        # Knot untangling / physical tracing.
        choice = self._first(self._untangling_options(inp))
        self.phase = Phase.PERCEPTION
        if choice is None:
            return Decision(None, reason="no knots and no endpoint to trace from")
        return Decision(*choice)

    def refused(self, decision: Decision, outcome: Outcome) -> None:
        if decision.params is not None:
            self._refused.append(decision.params)
        self.phase = self._entry_phase  # decide again from the same phase on the same frame

    def observe(self, primitive: Primitive, outcome: PrimitiveOutcome) -> None:
        self.last_primitive = Primitive(primitive)
        st = outcome.status
        self.recover = None
        if st in FAILED:
            self.recover = RecoveryCause.of(st)
            self.phase = Phase.PERCEPTION
        elif primitive == Primitive.PHYSICAL_TRACE and st is Outcome.ENDPOINT_REACHED:
            self.phase = Phase.DONE
        elif primitive == Primitive.PHYSICAL_TRACE and st is Outcome.KNOT_FOUND:
            self.holding = IsolateParams(Arm(outcome.detail["slider"]), Arm(outcome.detail["puller"]))
            self.phase = Phase.ISOLATION
        elif primitive == Primitive.ISOLATE_KNOT:
            self.holding = None
            self.phase = Phase.UNTANGLING  # back to knot detection
        elif st is Outcome.TIMEOUT:
            self.phase = Phase.PERCEPTION


POLICIES: dict[str, Callable[..., Policy]] = {"sgtm1": SGTM1}


def register(name: str, factory: Callable[..., Policy]) -> None:
    """Add a policy variant (later ``sgtm2`` and ours register beside ``sgtm1``)."""
    POLICIES[name] = factory


def make_policy(name: str, rng: np.random.Generator | None = None) -> Policy:
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose from {', '.join(sorted(POLICIES))}")
    return POLICIES[name](rng=rng or np.random.default_rng(0))
