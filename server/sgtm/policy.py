"""SGTM as a small explicit state machine (paper §IV-D and its algorithm figure), registered by name.

Each iteration has two phases. Active knot perception: both endpoints seen → Reidemeister move; none → shake from
the cable's centroid (from a random cable point if the previous move was a shake); exactly one → shake from it,
unless the previous move was a shake. Knot untangling: knots seen → dual-cage separation on the knot closest to
an endpoint (by visual tracing); none → physical tracing, which terminates at the far endpoint or stops at a
knot, isolates it and returns to knot detection. Shaking is the recovery move after any failed primitive.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from server.robot.types import Arm
from server.sgtm.primitives import (
    FAILED,
    DualCageParams,
    IsolateParams,
    Outcome,
    PrimitiveOutcome,
    ReidemeisterParams,
    ShakeParams,
    TraceParams,
)
from server.vision.percept import KnotDetection, Percept, TraceResult


class Phase(enum.StrEnum):
    PERCEPTION = "active_knot_perception"
    UNTANGLING = "knot_untangling"
    ISOLATION = "knot_isolation"  # tracing stopped at a knot; the arms still hold it
    DONE = "done"


@dataclass
class Decision:
    """What to do next: a primitive with its parameters, nothing this round (``None``), or terminate."""

    primitive: str | None
    params: object | None = None
    reason: str = ""
    terminate: bool = False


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
    def observe(self, primitive: str, outcome: PrimitiveOutcome) -> None:
        """Update the state machine with a primitive's outcome."""


def box_entry_index(path: np.ndarray, box: tuple[float, float, float, float], margin: float = 0.0) -> int | None:
    """Index of the first traced pixel inside the box, or None."""
    if len(path) == 0:
        return None
    u, v = path[:, 0], path[:, 1]
    inside = (u >= box[0] - margin) & (u <= box[2] + margin) & (v >= box[1] - margin) & (v <= box[3] + margin)
    hit = np.flatnonzero(inside)
    return int(hit[0]) if len(hit) else None


def closest_knot(percept: Percept, traces: list[TraceResult | None], margin_px: float = 20.0
                 ) -> tuple[KnotDetection, str]:
    """The knot closest to an endpoint: the first box a visual trace from an endpoint runs into; failing that,
    the box nearest an endpoint in the image; failing endpoints, the most confident."""
    best: tuple[float, KnotDetection, str] | None = None
    for ep, tr in zip(percept.endpoints, traces, strict=False):
        if tr is None:
            continue
        for k in percept.knots:
            idx = box_entry_index(tr.path, k.box, margin_px)
            if idx is None:
                # The trace stops at the first crossing, usually the knot's edge: measure to where it stopped.
                gap = float(np.linalg.norm(k.center - np.asarray(tr.stop_px)))
                half = 0.5 * max(k.box[2] - k.box[0], k.box[3] - k.box[1])
                if gap > half + margin_px:
                    continue
                idx = len(tr.path)
            if best is None or idx < best[0]:
                best = (idx, k, f"visual trace from endpoint ({ep.px[0]:.0f}, {ep.px[1]:.0f}) reaches it")
    if best is not None:
        return best[1], best[2]
    if percept.endpoints:
        eps = np.array([e.px for e in percept.endpoints])
        k = min(percept.knots, key=lambda k: float(np.linalg.norm(eps - k.center, axis=1).min()))
        return k, "nearest knot to an endpoint in the image (no trace reached a box)"
    return max(percept.knots, key=lambda k: k.score), "most confident knot (no endpoints)"


@dataclass
class SGTM1(Policy):
    """The paper's algorithm."""

    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    phase: Phase = Phase.PERCEPTION
    last_primitive: str | None = None
    recover: bool = False
    holding: IsolateParams | None = None
    name = "sgtm1"

    def needs_observation(self) -> bool:
        return self.phase is not Phase.ISOLATION and self.phase is not Phase.DONE

    def _shake(self, inp: PolicyInput, source: str) -> Decision:
        px = inp.cable_px
        if source == "centroid":
            c = px.mean(axis=0)
            p = px[int(np.argmin(np.linalg.norm(px - c, axis=1)))]
        else:
            p = px[int(self.rng.integers(len(px)))]
        return Decision("shake", ShakeParams(source, (float(p[0]), float(p[1]))),
                        f"shake from the cable's {source}" if source != "random" else "shake from a random point")

    def decide(self, inp: PolicyInput | None) -> Decision:
        if self.phase is Phase.DONE:
            return Decision(None, terminate=True, reason="the cable was traced end to end")
        if self.phase is Phase.ISOLATION:
            assert self.holding is not None
            return Decision("isolate_knot", self.holding, "physical tracing stopped at a knot")
        assert inp is not None
        eps = inp.percept.endpoints
        if len(inp.cable_px) == 0:
            return Decision(None, reason="no cable in view")
        if self.recover:
            self.recover = False
            self.phase = Phase.UNTANGLING
            source = "random" if self.last_primitive == "shake" else "centroid"
            d = self._shake(inp, source)
            d.reason = f"recovery after a failed {self.last_primitive}: " + d.reason
            return d
        if self.phase is Phase.PERCEPTION:
            self.phase = Phase.UNTANGLING
            if len(eps) >= 2:
                top = sorted(range(len(eps)), key=lambda i: -eps[i].score)[:2]
                return Decision("reidemeister", ReidemeisterParams(
                    (eps[top[0]].px, eps[top[1]].px), (inp.traces[top[0]], inp.traces[top[1]])),
                    "both endpoints visible")
            if not eps:
                if self.last_primitive == "shake":
                    return self._shake(inp, "random")
                return self._shake(inp, "centroid")
            if self.last_primitive != "shake":
                return Decision("shake", ShakeParams("endpoint", eps[0].px, inp.traces[0]), "one endpoint visible")
        # Knot untangling / physical tracing.
        self.phase = Phase.PERCEPTION
        if inp.percept.knots:
            knot, why = closest_knot(inp.percept, inp.traces)
            return Decision("dual_cage_separate", DualCageParams(knot), why)
        if eps:
            i = max(range(len(eps)), key=lambda i: eps[i].score)
            return Decision("physical_trace", TraceParams(eps[i].px, inp.traces[i]), "no knots detected")
        return Decision(None, reason="no knots and no endpoint to trace from")

    def observe(self, primitive: str, outcome: PrimitiveOutcome) -> None:
        self.last_primitive = primitive
        st = outcome.status
        if st in FAILED:
            self.recover = True
            self.phase = Phase.PERCEPTION
        elif primitive == "physical_trace" and st is Outcome.ENDPOINT_REACHED:
            self.phase = Phase.DONE
        elif primitive == "physical_trace" and st is Outcome.KNOT_FOUND:
            self.holding = IsolateParams(Arm(outcome.detail["slider"]), Arm(outcome.detail["puller"]))
            self.phase = Phase.ISOLATION
        elif primitive == "isolate_knot":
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
