"""Where a trial's actions and time went, from its event stream: the count and outcomes of each primitive, the
recovery shakes by the failure they answered, the plans refused before moving, physical tracing's segments, table
re-grasps and the re-grasps it lost the cable at (by why), and the trial clock split into robot motion, camera
exposures, perception and planning."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from server.sgtm.events import ActionFinished, ActionStarted, PlanRefused, TrialEvent, TrialFinished
from server.sgtm.policy import RecoveryCause
from server.sgtm.primitives import Primitive

TIME_KEYS = ("robot_s", "capture_s", "perception_s", "planning_s")


def _empty_primitive() -> dict[str, Any]:
    return {"count": 0, "outcomes": {}, **{k: 0.0 for k in TIME_KEYS}}


def action_mix(events: Sequence[TrialEvent]) -> dict[str, Any]:
    """The action mix of one trial (the ``action_mix`` of its result)."""
    per: dict[str, dict[str, Any]] = {p.value: _empty_primitive() for p in Primitive}
    recoveries = {c.value: 0 for c in RecoveryCause}
    refused: dict[str, dict[str, int]] = {}
    regrasps = segments = 0
    lost: dict[str, int] = {}
    for e in events:
        if isinstance(e, ActionStarted):
            per.setdefault(e.primitive, _empty_primitive())["count"] += 1
            if e.recovery is not None:
                recoveries[e.recovery] = recoveries.get(e.recovery, 0) + 1
        elif isinstance(e, ActionFinished):
            p = per.setdefault(e.primitive, _empty_primitive())
            p["outcomes"][e.outcome] = p["outcomes"].get(e.outcome, 0) + 1
            for k in TIME_KEYS:
                p[k] += float(e.timing.get(k, 0.0))
            if e.primitive == Primitive.PHYSICAL_TRACE:
                regrasps += int(e.detail.get("regrasps", 0))
                segments += int(e.detail.get("segments", 0))
                why = e.detail.get("regrasp")
                if isinstance(why, str):
                    lost[why] = lost.get(why, 0) + 1
        elif isinstance(e, PlanRefused):
            r = refused.setdefault(e.primitive, {})
            r[e.outcome] = r.get(e.outcome, 0) + 1
    for p in per.values():
        for k in TIME_KEYS:
            p[k] = round(p[k], 2)
    end = next((e.t for e in reversed(events) if isinstance(e, TrialFinished)), events[-1].t if events else 0.0)
    accounted = sum(p[k] for p in per.values() for k in TIME_KEYS)
    return {
        "actions": sum(p["count"] for p in per.values()),
        "per_primitive": per,
        "recovery_shakes": recoveries,
        "refused_plans": refused,
        "table_regrasps": regrasps,
        "regrasps_lost": lost,
        "trace_segments": segments,
        "trial_s": round(end, 2),
        "between_actions_s": round(max(end - accounted, 0.0), 2),
    }
