"""The action mix of a trial, from its event stream: here the traces lost at a table re-grasp, by why."""

from server.bench.report import describe, report
from server.sgtm.action_mix import action_mix
from server.sgtm.events import ActionFinished, ActionStarted, TrialFinished


def _trace(index: int, outcome: str, **detail) -> list:
    return [
        ActionStarted(index=index, primitive="physical_trace", params={}, t=10.0 * index),
        ActionFinished(
            index=index,
            primitive="physical_trace",
            outcome=outcome,
            duration_s=5.0,
            detail={"segments": 3, "regrasps": 1, **detail},
            timing={"robot_s": 5.0},
            t=10.0 * index + 5.0,
        ),
    ]


def test_traces_lost_at_a_table_regrasp_are_counted_by_why_and_reported():
    events = [
        *_trace(0, "grasp_missed", regrasp="no_regrasp_target"),
        *_trace(1, "grasp_missed", regrasp="no_regrasp_target"),
        *_trace(2, "grasp_missed", regrasp="no_lay_down_spot"),
        *_trace(3, "grasp_missed", arm="left"),  # the first grasp missed: not a re-grasp
        *_trace(4, "endpoint_reached"),
        TrialFinished(reason="terminated", result={}, t=50.0),
    ]
    mix = action_mix(events)
    assert mix["regrasps_lost"] == {"no_regrasp_target": 2, "no_lay_down_spot": 1}
    assert mix["table_regrasps"] == 5 and mix["actions"] == 5
    result = {
        "tier": 0,
        "untangled": True,
        "untangled_at_end": True,
        "terminated": True,
        "termination_correct": True,
        "false_termination": False,
        "time_to_untangle_s": 0.0,
        "time_to_terminate_s": 50.0,
        "knots_initial": 0,
        "knots_untangled": 0,
        "actions": 5,
        "duration_s": 50.0,
        "wall_s": 60.0,
        "sim_rtf": 0.8,
        "action_mix": mix,
    }
    row = {"spec": {"tier": 0, "seed": 0}, "result": result}
    rep = report([row, {**row, "spec": {"tier": 0, "seed": 1}}])
    assert rep["tiers"]["0"]["regrasps_lost"] == {"no_regrasp_target": 4, "no_lay_down_spot": 2}
    text = "\n".join(describe(rep))
    assert "traces lost at a table re-grasp (total): no_regrasp_target 4, no_lay_down_spot 2" in text
