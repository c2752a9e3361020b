"""The paper's metrics from an event stream, and the aggregates with Wilson intervals."""

import pytest

from server.sgtm.events import ActionStarted, GroundTruth, TrialFinished, parse_event
from server.sgtm.metrics import aggregate, compute, wilson


def gt(t, n):
    return GroundTruth(
        t=t,
        after_action=0,
        knot_type="3_1#4_1" if n == 2 else ("3_1" if n else "0_1"),
        n_knots=n,
        intervals=[],
        untangled=n == 0,
    )


def test_wilson_matches_the_paper_anchors():
    lo, hi = wilson(8, 12)
    assert (round(lo, 2), round(hi, 2)) == (0.39, 0.86)
    lo, hi = wilson(1, 12)
    assert (round(lo, 2), round(hi, 2)) == (0.01, 0.35)
    assert wilson(0, 0) == (0.0, 1.0)


def test_trial_metrics_from_events():
    ev = [
        gt(0, 2),
        ActionStarted(t=1, index=0, primitive="reidemeister", params={}),
        gt(40, 1),
        ActionStarted(t=41, index=1, primitive="dual_cage_separate", params={}),
        gt(120, 0),
        ActionStarted(t=121, index=2, primitive="physical_trace", params={}),
        gt(300, 0),
        TrialFinished(t=300, reason="terminated", result={}),
    ]
    r = compute(ev, 2, "terminated", wall_s=150.0)
    assert r.untangled and r.terminated and r.termination_correct and not r.false_termination
    assert r.actions == 3 and r.time_to_untangle_s == 120 and r.time_to_terminate_s == 300
    assert r.knots_initial == 2 and r.knots_untangled == 2 and r.time_to_untangle_knots_s == [40, 120]
    assert r.sim_rtf == pytest.approx(2.0)
    short = [*ev[:3], TrialFinished(t=1200, reason="time_cap", result={})]
    agg = aggregate([r, compute(short, 2, "time_cap", 1.0)])
    assert agg["untangle_1"]["k"] == 2 and agg["untangle_2"]["k"] == 1 and agg["verified"]["k"] == 1


def test_false_termination():
    ev = [gt(0, 1), ActionStarted(t=1, index=0, primitive="physical_trace", params={}), gt(100, 1)]
    r = compute(ev, 1, "terminated", 1.0)
    assert r.terminated and r.false_termination and not r.termination_correct


def test_events_round_trip_through_json():
    e = gt(3.5, 1)
    assert parse_event(e.model_dump_json()) == e
    with pytest.raises(ValueError):
        parse_event({"type": "nope"})


def test_a_trial_without_ground_truth_is_scored_on_what_the_robot_did():
    from server.sgtm.events import ActionStarted, TrialFinished
    from server.sgtm.metrics import compute

    events = [ActionStarted(index=0, primitive="shake", params={}), TrialFinished(reason="terminated", result={})]
    for i, e in enumerate(events):
        e.seq, e.t = i, 10.0 * (i + 1)
    r = compute(events, 0, "terminated", 30.0)
    assert not r.ground_truth and r.actions == 1 and r.terminated and r.time_to_terminate_s == 20.0
    assert not r.untangled and not r.termination_correct and not r.false_termination
