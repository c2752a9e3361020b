"""The paper's evaluation protocol: which trials a tier gets (spread over its cells), and the three tables its
finished trials score into, with the paper's numbers beside them."""

from __future__ import annotations

from typing import Any

from server.core import Knot, Position, Separation, Tightness, TrialSpec
from server.sgtm.metrics import TrialResult, aggregate
from server.sgtm.paper import PAPER_TABLES

T1_CELLS = [(t, p) for t in Tightness for p in Position]
T2_CELLS = [(t, s) for t in Tightness for s in Separation]
KNOTS = tuple(Knot)


def protocol(
    tiers: list[int], per_tier: int, seed: int, policy: str, perception: str, time_cap_s: float | None = None
) -> list[TrialSpec]:
    """N trials per tier, spread evenly over the tier's cells (and knot types in tier 1)."""
    out = []
    for tier in tiers:
        for i in range(per_tier):
            kw: dict[str, Any] = {}
            if tier == 1:
                t, p = T1_CELLS[i % len(T1_CELLS)]
                kw = {"tightness": t, "position": p, "knot": KNOTS[(i // len(T1_CELLS)) % 2]}
            elif tier == 2:
                t, s = T2_CELLS[i % len(T2_CELLS)]
                kw = {"tightness": t, "separation": s}
            out.append(
                TrialSpec(tier=tier, seed=seed + i, policy=policy, perception=perception, time_cap_s=time_cap_s, **kw)
            )
    return out


def result_of(d: dict[str, Any]) -> TrialResult:
    """A stored result dict back as a ``TrialResult``."""
    d = {k: v for k, v in d.items() if k != "sim_rtf"}
    return TrialResult(**d)


def tables(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The paper's three tables from finished trials: tier 0 overall, tiers 1 and 2 by loose / dense."""
    by: dict[str, list[TrialResult]] = {}
    for row in rows:
        spec, res = row["spec"], result_of(row["result"])
        key = f"tier{spec['tier']}" if spec["tier"] == 0 else f"tier{spec['tier']}_{spec.get('tightness')}"
        by.setdefault(key, []).append(res)
        by.setdefault(f"tier{spec['tier']}_all", []).append(res)
    out: dict[str, Any] = {k: aggregate(v) for k, v in sorted(by.items())}
    walls = [r["result"]["wall_s"] for r in rows]
    rtfs = [r["result"]["sim_rtf"] for r in rows]
    out["mean_wall_s_per_trial"] = round(sum(walls) / len(walls), 1) if walls else None
    out["mean_sim_rtf"] = round(sum(rtfs) / len(rtfs), 3) if rtfs else None
    out["paper"] = PAPER_TABLES
    return out
