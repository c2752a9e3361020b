"""The automatic failure-mode rules (A–F) fire on constructed event histories, and only there."""

from server.sgtm.events import ActionFinished, ActionStarted, Fault, GroundTruth, Perceived, StopChecked
from server.sgtm.failures import classify
from server.sgtm.metrics import compute


def gt(t, n, kind="3_1", interval=(0.4, 0.6), box=(100, 100, 200, 200), frac=1.0, fell=False):
    return GroundTruth(
        t=t,
        after_action=0,
        knot_type=kind if n else "0_1",
        n_knots=n,
        intervals=[[interval[0], interval[1], kind]] if n else [],
        untangled=n == 0,
        knot_boxes_px=[list(box)] if n else [],
        fraction_in_workspace=frac,
        fell_off_table=fell,
    )


def modes(events, reason="time_cap", tier=1):
    r = compute(events, tier, reason, wall_s=1.0)
    return classify(events, r)


def test_verified_success_has_no_failure_modes():
    ev = [
        gt(0, 1),
        ActionStarted(t=1, index=0, primitive="dual_cage_separate", params={}),
        gt(50, 0),
        ActionStarted(t=60, index=1, primitive="physical_trace", params={}),
        gt(200, 0),
    ]
    assert modes(ev, reason="terminated") == []


def test_a_knot_never_detected():
    ev = [gt(0, 1), Perceived(t=1, frame_id=0, endpoints=[], knots=[], compute_s=0.1), gt(900, 1)]
    assert "A" in modes(ev)
    seen = [
        gt(0, 1),
        Perceived(t=1, frame_id=0, endpoints=[], knots=[{"box": [110, 110, 190, 190]}], compute_s=0.1),
        gt(900, 1),
    ]
    assert "A" not in modes(seen)


def test_cable_leaving_the_workspace():
    assert "B" in modes([gt(0, 1), gt(10, 1, frac=0.7), gt(900, 1)])
    assert "B" in modes([gt(0, 1), gt(10, 1, fell=True), gt(900, 1)])
    assert "B" not in modes([gt(0, 1), gt(10, 1, frac=0.95), gt(900, 1)])


def test_repeated_false_knot_stops_until_timeout():
    stop = {"decision": "knot"}
    ev = [
        gt(0, 0),
        StopChecked(t=10, frame_id=1, segment=3, remaining_m=1.0, result=stop, compute_s=0.1),
        gt(20, 0),
        StopChecked(t=30, frame_id=2, segment=2, remaining_m=1.0, result=stop, compute_s=0.1),
        gt(900, 0),
    ]
    assert "C" in modes(ev)
    assert "C" not in modes(ev, reason="terminated")
    assert "C" not in modes([*ev[:2], gt(900, 0)])  # one false stop is not "repeated"


def test_missed_knot_tightened_by_tracing():
    ev = [
        gt(0, 1, interval=(0.4, 0.6)),
        ActionStarted(t=1, index=0, primitive="physical_trace", params={}),
        ActionFinished(t=100, index=0, primitive="physical_trace", outcome="endpoint_reached", duration_s=99),
        gt(100, 1, interval=(0.45, 0.52)),
        gt(900, 1, interval=(0.45, 0.52)),
    ]
    assert "D" in modes(ev)
    loose = [*ev[:3], gt(100, 1, interval=(0.41, 0.6)), gt(900, 1, interval=(0.41, 0.6))]
    assert "D" not in modes(loose)


def test_untangled_but_not_verified_in_time():
    assert "E" in modes([gt(0, 1), gt(300, 0), gt(900, 0)])
    assert "E" not in modes([gt(0, 1), gt(300, 0), gt(900, 1)])


def test_robot_fault():
    ev = [gt(0, 1), Fault(t=5, kind="NearSingularity", detail="x"), gt(900, 1)]
    assert "F" in modes(ev, reason="faults")
    assert "F" not in modes([gt(0, 1), gt(900, 1)])
