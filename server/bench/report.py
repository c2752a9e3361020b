"""``sgtm trials report``: where a protocol log's actions and trial time went, per tier, per primitive and per
cause, beside the paper's figures where it gives them (mean actions and times; it reports no per-primitive
counts)."""

from __future__ import annotations

from collections.abc import Sequence

from server.bench.trials import describe as describe_tables
from server.sgtm.action_mix import TIME_KEYS
from server.sgtm.paper import PAPER_TABLES
from server.sgtm.protocol import tables

WALL_KEYS = ("physics_s", "render_s", "motion_checks_s", "perception_s", "planning_s")


def _paper_tier(tier: int) -> dict:
    """The paper's mean actions and verification time for a tier (loose and dense averaged, trials weighted)."""
    if tier == 0:
        t = PAPER_TABLES["tier0"]
        return {"mean_actions": t["mean_actions"], "mean_time_to_verify_s": t["mean_time_to_verify_s"]}
    cols = PAPER_TABLES[f"tier{tier}"]
    acts = [c["mean_actions"] for c in cols.values()]
    verify = [c["mean_time_to_verify_s"] for c in cols.values() if c["mean_time_to_verify_s"] is not None]
    return {
        "mean_actions": round(sum(acts) / len(acts), 2),
        "mean_time_to_verify_s": round(sum(verify) / len(verify), 1) if verify else None,
    }


def _mean(xs: Sequence[float]) -> float | None:
    return round(sum(xs) / len(xs), 2) if xs else None


def _group(rows: Sequence[dict]) -> dict:
    n = len(rows)
    mixes = [r["result"].get("action_mix") or {} for r in rows]
    per: dict[str, dict] = {}
    recoveries: dict[str, int] = {}
    refused: dict[str, dict[str, int]] = {}
    lost: dict[str, int] = {}
    for m in mixes:
        for why, c in (m.get("regrasps_lost") or {}).items():
            lost[why] = lost.get(why, 0) + c
        for prim, p in (m.get("per_primitive") or {}).items():
            q = per.setdefault(prim, {"count": 0, "outcomes": {}, **{k: 0.0 for k in TIME_KEYS}})
            q["count"] += p["count"]
            for o, c in p["outcomes"].items():
                q["outcomes"][o] = q["outcomes"].get(o, 0) + c
            for k in TIME_KEYS:
                q[k] += p.get(k, 0.0)
        for cause, c in (m.get("recovery_shakes") or {}).items():
            recoveries[cause] = recoveries.get(cause, 0) + c
        for prim, causes in (m.get("refused_plans") or {}).items():
            for cause, c in causes.items():
                refused.setdefault(prim, {})[cause] = refused.setdefault(prim, {}).get(cause, 0) + c
    trial_s = sum(r["result"].get("duration_s", 0.0) for r in rows)
    per_trial = {
        prim: {
            "per_trial": round(q["count"] / n, 2),
            "outcomes": q["outcomes"],
            **{f"{k[:-2]}_s_per_trial": round(q[k] / n, 1) for k in TIME_KEYS},
            "share_of_trial_time": round(sum(q[k] for k in TIME_KEYS) / trial_s, 3) if trial_s else None,
        }
        for prim, q in sorted(per.items())
        if q["count"]
    }
    traces = sum((m.get("per_primitive") or {}).get("physical_trace", {}).get("count", 0) for m in mixes)
    walls = [r["result"].get("wall_profile") or {} for r in rows]
    wall_s = [r["result"].get("wall_s", 0.0) for r in rows]
    wall = {k: _mean([w.get(k, 0.0) for w in walls]) for k in WALL_KEYS}
    mean_wall = _mean(wall_s)
    if mean_wall is not None:
        wall["other_s"] = round(mean_wall - sum(v or 0.0 for v in wall.values()), 2)
    return {
        "trials": n,
        "mean_actions": _mean([r["result"]["actions"] for r in rows]),
        "mean_trial_s": _mean([r["result"].get("duration_s", 0.0) for r in rows]),
        "mean_time_to_verify_s": _mean(
            [r["result"]["time_to_terminate_s"] for r in rows if r["result"].get("termination_correct")]
        ),
        "per_primitive": per_trial,
        "recovery_shakes": {c: round(v / n, 2) for c, v in sorted(recoveries.items())},
        "recovery_shakes_total": recoveries,
        "refused_plans": refused,
        "table_regrasps_per_trace": round(sum(m.get("table_regrasps", 0) for m in mixes) / traces, 2)
        if traces
        else None,
        "regrasps_lost": lost,
        "segments_per_trace": round(sum(m.get("trace_segments", 0) for m in mixes) / traces, 2) if traces else None,
        "mean_wall_s": mean_wall,
        "wall_s_per_trial": wall,
    }


def report(rows: Sequence[dict]) -> dict:
    """The paper's three tables over the log (``tables``), and per tier and over all trials the action mix
    aggregated, with the paper's figures beside."""
    tiers = sorted({r["spec"]["tier"] for r in rows})
    out: dict = {"tables": tables(list(rows)), "tiers": {}}
    for t in tiers:
        g = _group([r for r in rows if r["spec"]["tier"] == t])
        g["paper"] = _paper_tier(t)
        out["tiers"][str(t)] = g
    out["all"] = _group(rows) if rows else {"trials": 0}
    out["perception"] = sorted({r["spec"].get("perception") for r in rows})
    out["policy"] = sorted({r["spec"].get("policy") for r in rows})
    return out


def _v(x) -> str:
    return "–" if x is None else f"{x:g}"


def describe(rep: dict) -> list[str]:
    lines = [
        f"policy {', '.join(map(str, rep['policy']))}; perception {', '.join(map(str, rep['perception']))}",
        "",
        *describe_tables(rep["tables"]),
        "",
        "Where the actions and the time went",
    ]
    for label, g in [*((f"Tier {t}", g) for t, g in rep["tiers"].items()), ("All tiers", rep["all"])]:
        if not g.get("trials"):
            continue
        paper = g.get("paper", {})
        lines += [
            "",
            f"{label}: {g['trials']} trials",
            f"  mean actions {_v(g['mean_actions'])} (paper {_v(paper.get('mean_actions'))}); "
            f"mean trial time {_v(g['mean_trial_s'])} s; mean time to verified termination "
            f"{_v(g['mean_time_to_verify_s'])} s (paper {_v(paper.get('mean_time_to_verify_s'))})",
            "  primitive             per trial   robot s  capture s  percep s  planning s  share   outcomes",
        ]
        for prim, p in g["per_primitive"].items():
            outcomes = ", ".join(f"{o} {c}" for o, c in sorted(p["outcomes"].items(), key=lambda oc: -oc[1]))
            share = "–" if p["share_of_trial_time"] is None else f"{100 * p['share_of_trial_time']:.0f}%"
            lines.append(
                f"  {prim:20} {p['per_trial']:10g} {p['robot_s_per_trial']:9g} {p['capture_s_per_trial']:10g}"
                f" {p['perception_s_per_trial']:9g} {p['planning_s_per_trial']:11g} {share:>6}   {outcomes}"
            )
        rec = ", ".join(f"{c} {v:g}" for c, v in g["recovery_shakes"].items() if v) or "none"
        lines.append(f"  recovery shakes per trial, by cause: {rec}")
        ref = (
            "; ".join(f"{p}: " + ", ".join(f"{c} {n}" for c, n in cs.items()) for p, cs in g["refused_plans"].items())
            or "none"
        )
        lines.append(f"  plans refused before moving (total): {ref}")
        lines.append(
            f"  physical tracing: {_v(g['segments_per_trace'])} segments and "
            f"{_v(g['table_regrasps_per_trace'])} table re-grasps per trace"
        )
        if g["regrasps_lost"]:  # logs from before the trace said why carry none
            lost = ", ".join(f"{why} {n}" for why, n in g["regrasps_lost"].items())
            lines.append(f"  traces lost at a table re-grasp (total): {lost}")
        w = g["wall_s_per_trial"]
        lines.append(
            f"  wall time per trial {_v(g['mean_wall_s'])} s: "
            + ", ".join(f"{k[:-2].replace('_', ' ')} {_v(v)}" for k, v in w.items())
        )
    return lines
