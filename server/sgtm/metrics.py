"""The paper's per-trial metrics from a trial's event stream, and the per-tier aggregates of its tables."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from server.sgtm.action_mix import action_mix
from server.sgtm.events import ActionStarted, GroundTruth, TrialEvent, TrialFinished


@dataclass
class TrialResult:
    tier: int
    untangled: bool  # the cable reached an untangled state (ground truth), as the paper counts success
    untangled_at_end: bool
    terminated: bool
    termination_correct: bool  # terminated while untangled
    false_termination: bool  # terminated while knotted
    actions: int
    time_to_untangle_s: float | None  # first untangled state (0 for tier 0)
    time_to_terminate_s: float | None
    knots_initial: int
    knots_untangled: int  # most knots removed at any point (tier 2: 1 or 2)
    time_to_untangle_knots_s: list[float] = field(default_factory=list)  # [first knot, second knot]
    duration_s: float = 0.0
    wall_s: float = 0.0
    reason: str = ""
    failure_modes: list[str] = field(default_factory=list)
    action_mix: dict[str, Any] = field(default_factory=dict)  # where the actions and trial time went (action_mix.py)
    wall_profile: dict[str, Any] = field(default_factory=dict)  # where the wall-clock time went (simulated trials)
    # False on hardware: no ground truth, so untangling is unknown (reported False) until an operator records it
    ground_truth: bool = True

    @property
    def sim_rtf(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sim_rtf"] = round(self.sim_rtf, 3)
        for k in ("time_to_untangle_s", "time_to_terminate_s", "duration_s", "wall_s"):
            if d[k] is not None:
                d[k] = round(d[k], 2)
        d["time_to_untangle_knots_s"] = [round(t, 2) for t in self.time_to_untangle_knots_s]
        return d


def compute(events: Sequence[TrialEvent], tier: int, reason: str, wall_s: float) -> TrialResult:
    """Score one trial from its events (the ground-truth snapshots are the simulator's side channel)."""
    truth = [e for e in events if isinstance(e, GroundTruth)]
    finished = [e for e in events if isinstance(e, TrialFinished)]
    end_t = finished[-1].t if finished else (events[-1].t if events else 0.0)
    terminated = reason == "terminated"
    if not truth:  # a robot trial: what the robot did is known, whether the cable is untangled is not
        return TrialResult(
            tier=tier,
            untangled=False,
            untangled_at_end=False,
            terminated=terminated,
            termination_correct=False,
            false_termination=False,
            actions=sum(isinstance(e, ActionStarted) for e in events),
            time_to_untangle_s=None,
            time_to_terminate_s=end_t if terminated else None,
            knots_initial=0,
            knots_untangled=0,
            duration_s=end_t,
            wall_s=wall_s,
            reason=reason,
            action_mix=action_mix(events),
            ground_truth=False,
        )
    n0 = truth[0].n_knots
    first_untangled = next((g.t for g in truth if g.untangled), None)
    if truth[0].untangled:
        first_untangled = 0.0
    k_times = [
        next(g.t for g in truth if g.n_knots <= n0 - k)
        for k in range(1, n0 + 1)
        if any(g.n_knots <= n0 - k for g in truth)
    ]
    final = truth[-1]
    return TrialResult(
        tier=tier,
        untangled=first_untangled is not None,
        untangled_at_end=final.untangled,
        terminated=terminated,
        termination_correct=terminated and final.untangled,
        false_termination=terminated and not final.untangled,
        actions=sum(isinstance(e, ActionStarted) for e in events),
        time_to_untangle_s=first_untangled,
        time_to_terminate_s=end_t if terminated else None,
        knots_initial=n0,
        knots_untangled=max(0, n0 - min(g.n_knots for g in truth)),
        time_to_untangle_knots_s=k_times,
        duration_s=end_t,
        wall_s=wall_s,
        reason=reason,
        action_mix=action_mix(events),
    )


# ------------------------------------------------------------------ aggregates
def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial rate (95 % by default); (0, 1) for n = 0."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate(successes: int, n: int) -> dict[str, Any]:
    lo, hi = wilson(successes, n)
    return {
        "k": successes,
        "n": n,
        "rate": round(successes / n, 4) if n else None,
        "wilson95": [round(lo, 3), round(hi, 3)],
    }


def _mean(xs: Sequence[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return round(sum(v) / len(v), 2) if v else None


FAILURE_MODES = ("A", "B", "C", "D", "E", "F")


def aggregate(results: Sequence[TrialResult]) -> dict[str, Any]:
    """One table column: the paper's rates (with Wilson intervals), means and failure counts."""
    n = len(results)
    succ = [r for r in results if r.untangled]
    one = [r for r in results if r.knots_untangled >= 1]
    both = [r for r in results if r.knots_initial >= 2 and r.knots_untangled >= 2]
    return {
        "trials": n,
        "untangled": rate(len(succ), n),
        "untangle_1": rate(len(one), n),
        "untangle_2": rate(len(both), n),
        "verified": rate(sum(r.termination_correct for r in results), n),
        "verified_of_untangled": rate(sum(r.termination_correct for r in succ), len(succ)),
        "false_terminations": sum(r.false_termination for r in results),
        "mean_actions": _mean([r.actions for r in results]),
        "mean_time_to_untangle_s": _mean([r.time_to_untangle_s for r in succ]),
        "mean_time_to_untangle_1_s": _mean([r.time_to_untangle_knots_s[0] for r in one]),
        "mean_time_to_untangle_2_s": _mean([r.time_to_untangle_knots_s[1] for r in both]),
        "mean_time_to_verify_s": _mean([r.time_to_terminate_s for r in results if r.termination_correct]),
        "failures": {m: sum(m in r.failure_modes for r in results) for m in FAILURE_MODES},
        "mean_wall_s": _mean([r.wall_s for r in results]),
    }
