"""Automatic failure-mode classification (paper §V-D, modes A–F) from a simulated trial's events and result.

Each rule reads only the event stream, whose ground-truth snapshots come from the simulator; an operator can
confirm or override these in the service. A trial can show several modes; a successful, verified trial none.

- **A** (knot never detected): the trial ended knotted, and the knot it ended with was never inside a knot box
  perception reported while it existed (no detection overlapped its projected interval).
- **B** (cable left the workspace): at some snapshot cable fell off the table or more than ``b_outside``
  of its vertices lay outside the reachable workspace.
- **C** (false knots until timeout): the trial ran out of time, and physical tracing stopped on KNOT at least
  ``c_min_false`` times while the cable was untangled.
- **D** (missed knot, tightened): a physical trace passed a knot (knotted before, no KNOT stop) and the knot's
  interval shrank to at most ``d_tighten`` of its length before the trace.
- **E** (no time to verify): the cable was untangled at the end but the time ran out before termination.
- **F** (robot fault): a robot fault occurred in a trial that did not end verified.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from server.sgtm.events import (
    ActionFinished,
    ActionStarted,
    Fault,
    GroundTruth,
    Perceived,
    StopChecked,
    TrialEvent,
)
from server.sgtm.metrics import TrialResult


@dataclass(frozen=True)
class FailureRules:
    b_outside: float = 0.1
    c_min_false: int = 2
    d_tighten: float = 0.75
    a_min_overlap: float = 0.3  # of the true knot box covered by a detection


def _overlap(truth_box: Sequence[float], det: Sequence[float]) -> float:
    """Fraction of the true box covered by the detection."""
    ix = max(0.0, min(truth_box[2], det[2]) - max(truth_box[0], det[0]))
    iy = max(0.0, min(truth_box[3], det[3]) - max(truth_box[1], det[1]))
    area = max((truth_box[2] - truth_box[0]) * (truth_box[3] - truth_box[1]), 1e-9)
    return ix * iy / area


def _truth_before(events: Sequence[TrialEvent], i: int) -> GroundTruth | None:
    for e in reversed(events[:i]):
        if isinstance(e, GroundTruth):
            return e
    return None


def rule_a(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules) -> bool:
    truth = [e for e in events if isinstance(e, GroundTruth)]
    if not truth or truth[-1].untangled:
        return False
    final = truth[-1]
    # The final knot configuration has existed since the last snapshot with a different knot type.
    since = max((i for i, g in enumerate(truth) if g.knot_type != final.knot_type), default=-1) + 1
    t_from = truth[since].t
    for i, e in enumerate(events):
        if not isinstance(e, Perceived) or e.t < t_from:
            continue
        g = _truth_before(events, i)
        boxes = g.knot_boxes_px if g is not None else final.knot_boxes_px
        for tb in boxes:
            if any(_overlap(tb, k["box"]) >= rules.a_min_overlap for k in e.knots):
                return False
    return True


def rule_b(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules) -> bool:
    return any(
        isinstance(e, GroundTruth) and (e.fell_off_table or e.fraction_in_workspace < 1 - rules.b_outside)
        for e in events
    )


def rule_c(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules) -> bool:
    if result.reason != "time_cap":
        return False
    false_knots = 0
    for i, e in enumerate(events):
        if isinstance(e, StopChecked) and e.result.get("decision") == "knot":
            g = _truth_before(events, i)
            if g is not None and g.untangled:
                false_knots += 1
    return false_knots >= rules.c_min_false


def _interval_length(g: GroundTruth) -> float:
    return min((float(b) - float(a) for a, b, _ in g.intervals), default=0.0)


def rule_d(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules) -> bool:
    for i, e in enumerate(events):
        if not (isinstance(e, ActionFinished) and e.primitive == "physical_trace" and e.outcome != "knot_found"):
            continue
        start = next(
            (j for j in range(i, -1, -1) if isinstance(s := events[j], ActionStarted) and s.index == e.index), None
        )
        before = _truth_before(events, start) if start is not None else None
        after = next((x for x in events[i:] if isinstance(x, GroundTruth)), None)
        if before is None or after is None or before.untangled or after.untangled:
            continue
        if _interval_length(after) <= rules.d_tighten * _interval_length(before):
            return True
    return False


def rule_e(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules) -> bool:
    return result.reason == "time_cap" and result.untangled_at_end


def rule_f(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules) -> bool:
    return not result.termination_correct and any(isinstance(e, Fault) for e in events)


RULES = {"A": rule_a, "B": rule_b, "C": rule_c, "D": rule_d, "E": rule_e, "F": rule_f}


def classify(events: Sequence[TrialEvent], result: TrialResult, rules: FailureRules | None = None) -> list[str]:
    """The failure modes a finished trial shows (none for a verified success)."""
    rules = rules or FailureRules()
    if result.termination_correct:
        return []
    return [m for m, rule in RULES.items() if rule(events, result, rules)]


#: The paper's wording of each failure mode (§V-D), shown where operators log them.
MODE_NAMES = {
    "A": "Unseen or complex knots form and are not detected",
    "B": "The cable falls out of the reachable workspace",
    "C": "Repeated false-positive knots during physical tracing hit the time limit",
    "D": "Missed knots during physical tracing cause knots to tighten",
    "E": "Knot untangled, but not enough time to check termination",
    "F": "Robot system or reset errors",
}
