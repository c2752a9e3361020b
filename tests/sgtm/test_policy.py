"""Each branch of the SGTM state machine (paper §IV-D) on synthetic percepts."""

import numpy as np
import pytest

from server.core import Arm
from server.sgtm.policy import POLICIES, SGTM1, Phase, PolicyInput, closest_knot, make_policy
from server.sgtm.primitives import Outcome, PrimitiveOutcome
from server.vision.percept import Keypoint, KnotDetection, Percept, TraceEnd, TraceResult

CABLE = np.array([[100.0 + i, 200.0] for i in range(400)])  # a horizontal cable in the image


def ep(u, v, score=1.0):
    return Keypoint((u, v), score)


def knot(u0, v0, u1, v1):
    return KnotDetection((u0, v0, u1, v1), "overhand", 0.9, ((u0 + 5, v0 + 5), (u1 - 5, v1 - 5)))


def trace_from(u, v, to_u):
    path = np.array([[x, v] for x in np.arange(u, to_u, 1.0 if to_u > u else -1.0)])
    return TraceResult(path, TraceEnd.CROSSING, tuple(path[-1]), tuple(path[max(0, len(path) - 100)]), (1.0, 0.0))


def inp(endpoints=(), knots=(), traces=None):
    eps = list(endpoints)
    return PolicyInput(Percept(eps, list(knots)), traces if traces is not None else [None] * len(eps), CABLE)


def test_registered_as_sgtm1():
    assert "sgtm1" in POLICIES
    assert isinstance(make_policy("sgtm1"), SGTM1)
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("nope")


def test_both_endpoints_give_a_reidemeister_move_then_knot_detection():
    p = SGTM1()
    d = p.decide(inp([ep(100, 200), ep(499, 200)]))
    assert d.primitive == "reidemeister"
    p.observe("reidemeister", PrimitiveOutcome(Outcome.OK))
    assert p.phase is Phase.UNTANGLING


def test_no_endpoints_shake_from_the_centroid_then_from_a_random_point():
    p = SGTM1()
    d = p.decide(inp())
    assert d.primitive == "shake" and d.params.source == "centroid"
    assert abs(d.params.px[0] - CABLE[:, 0].mean()) <= 1
    p.observe("shake", PrimitiveOutcome(Outcome.OK))
    assert p.decide(inp()).primitive is None  # phase 2 has nothing to trace from
    d = p.decide(inp())
    assert d.primitive == "shake" and d.params.source == "random"


def test_one_endpoint_shakes_from_it_unless_the_last_move_was_a_shake():
    p = SGTM1()
    d = p.decide(inp([ep(100, 200)]))
    assert d.primitive == "shake" and d.params.source == "endpoint" and d.params.px == (100, 200)
    p.observe("shake", PrimitiveOutcome(Outcome.OK))
    p.decide(inp([ep(100, 200)], traces=[trace_from(100, 200, 300)]))  # phase 2: traces
    p.observe("physical_trace", PrimitiveOutcome(Outcome.TRACE_LOST))
    p.last_primitive = "shake"
    d = p.decide(inp([ep(100, 200)], traces=[trace_from(100, 200, 300)]))
    assert d.primitive == "physical_trace"  # straight to phase 2, no second shake


def test_knots_give_dual_cage_separation_on_the_knot_an_endpoint_trace_reaches_first():
    near, far = knot(200, 190, 240, 210), knot(400, 190, 440, 210)
    p = SGTM1(phase=Phase.UNTANGLING)
    d = p.decide(inp([ep(100, 200)], [far, near], traces=[trace_from(100, 200, 450)]))
    assert d.primitive == "dual_cage_separate" and d.params.knot is near
    k, why = closest_knot(Percept([ep(100, 200)], [far, near]), [trace_from(100, 200, 450)])
    assert k is near and "visual trace" in why


def test_no_knots_trace_physically_from_the_best_endpoint():
    p = SGTM1(phase=Phase.UNTANGLING)
    tr = [trace_from(100, 200, 300), trace_from(499, 200, 300)]
    d = p.decide(inp([ep(100, 200, 0.5), ep(499, 200, 0.9)], traces=tr))
    assert d.primitive == "physical_trace" and d.params.endpoint_px == (499, 200)


def test_tracing_outcomes_terminate_or_isolate_and_return_to_knot_detection():
    p = SGTM1(phase=Phase.UNTANGLING)
    p.decide(inp([ep(100, 200)], traces=[trace_from(100, 200, 300)]))
    p.observe("physical_trace", PrimitiveOutcome(Outcome.KNOT_FOUND, {"slider": "left", "puller": "right"}))
    assert not p.needs_observation()
    d = p.decide(None)
    assert d.primitive == "isolate_knot" and d.params.slider is Arm.LEFT
    p.observe("isolate_knot", PrimitiveOutcome(Outcome.OK))
    assert p.phase is Phase.UNTANGLING  # knot detection next, not endpoint perception
    p.observe("physical_trace", PrimitiveOutcome(Outcome.ENDPOINT_REACHED))
    assert p.decide(None).terminate


def test_a_failed_primitive_is_followed_by_a_recovery_shake():
    p = SGTM1(phase=Phase.UNTANGLING)
    p.observe("dual_cage_separate", PrimitiveOutcome(Outcome.FAULT))
    d = p.decide(inp([ep(100, 200), ep(499, 200)]))
    assert d.primitive == "shake" and "recovery" in d.reason


def test_a_refused_plan_is_replaced_by_the_next_choice_on_the_same_frame():
    near, far = knot(200, 190, 240, 210), knot(400, 190, 440, 210)
    p = SGTM1(phase=Phase.UNTANGLING)
    frame = inp([ep(100, 200)], [far, near], traces=[trace_from(100, 200, 450)])
    d = p.decide(frame)
    assert d.primitive == "dual_cage_separate" and d.params.knot is near
    p.refused(d, Outcome.UNREACHABLE)
    d = p.decide(frame)
    assert d.primitive == "dual_cage_separate" and d.params.knot is far
    p.refused(d, Outcome.UNREACHABLE)
    d = p.decide(frame)  # no knot is reachable: carry the nearest one toward the middle
    assert d.primitive == "shake" and d.params.source == "knot" and d.recovery is None


def test_both_endpoints_but_not_both_graspable_shakes_from_an_endpoint():
    p = SGTM1()
    frame = inp([ep(100, 200), ep(499, 200)], traces=[trace_from(100, 200, 300), trace_from(499, 200, 300)])
    d = p.decide(frame)
    assert d.primitive == "reidemeister"
    p.refused(d, Outcome.UNREACHABLE)
    d = p.decide(frame)
    assert d.primitive == "shake" and d.params.source == "endpoint"


def test_recovery_shakes_name_the_failure_they_answer():
    p = SGTM1(phase=Phase.UNTANGLING)
    p.observe("dual_cage_separate", PrimitiveOutcome(Outcome.GRASP_MISSED))
    d = p.decide(inp([ep(100, 200), ep(499, 200)]))
    assert d.primitive == "shake" and d.recovery == "grasp_missed"
