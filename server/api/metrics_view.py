"""The metrics page's view model: the paper's three tables as rows of ours beside the paper's, and the charts,
from the tables ``server.sgtm.protocol.tables`` computes."""

from __future__ import annotations

from typing import Any

from server.api import charts
from server.core import Tightness
from server.sgtm.metrics import FAILURE_MODES
from server.sgtm.paper import PAPER_TABLES

SERIES_COLOURS = {"untangled": "#3e7cb1", "verified termination": "#58a55c"}


def _fmt_rate(r: dict | None) -> str:
    if not r or not r.get("n"):
        return "–"
    lo, hi = r["wilson95"]
    return f"{r['k']}/{r['n']} ({r['rate']:.0%}) [{lo:.0%}–{hi:.0%}]"


def _fmt_paper(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, tuple | list):
        k, n = v
        return f"{k}/{n} ({k / n:.0%})" if n else f"{k}/{n}"
    return f"{v:g}"


def _fmt_num(v: Any) -> str:
    return "–" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v))


TABLE_ROWS: dict[int, list[tuple[str, str, str]]] = {  # tier -> (label, key, kind)
    0: [
        ("Trials", "trials", "n"),
        ("Verified termination", "verified", "rate"),
        ("Actions (mean)", "mean_actions", "num"),
        ("Time to verify (s, mean)", "mean_time_to_verify_s", "num"),
    ],
    1: [
        ("Trials", "trials", "n"),
        ("Untangled", "untangled", "rate"),
        ("Verified, of untangled", "verified_of_untangled", "rate"),
        ("Actions (mean)", "mean_actions", "num"),
        ("Time to untangle (s, mean)", "mean_time_to_untangle_s", "num"),
        ("Time to verify (s, mean)", "mean_time_to_verify_s", "num"),
    ],
    2: [
        ("Trials", "trials", "n"),
        ("First knot untangled", "untangle_1", "rate"),
        ("Both knots untangled", "untangle_2", "rate"),
        ("Verified, of untangled", "verified_of_untangled", "rate"),
        ("Actions (mean)", "mean_actions", "num"),
        ("Time to first knot (s, mean)", "mean_time_to_untangle_1_s", "num"),
        ("Time to both knots (s, mean)", "mean_time_to_untangle_2_s", "num"),
        ("Time to verify (s, mean)", "mean_time_to_verify_s", "num"),
    ],
}


def table(tier: int, tabs: dict) -> dict:
    cols = (
        [("all trials", "tier0", PAPER_TABLES["tier0"])]
        if tier == 0
        else [(c, f"tier{tier}_{c}", PAPER_TABLES[f"tier{tier}"][c]) for c in Tightness]
        + [("all", f"tier{tier}_all", None)]
    )
    rows = []
    for label, key, kind in TABLE_ROWS[tier]:
        cells = []
        for _name, ours_key, paper in cols:
            ours = tabs.get(ours_key)
            v = ours.get(key) if ours else None
            shown = _fmt_rate(v) if kind == "rate" else _fmt_num(v if ours else None)
            cells.append((shown, _fmt_paper(paper.get(key)) if paper is not None else ""))
        rows.append((label, cells))
    for m in FAILURE_MODES:
        cells = []
        for _name, ours_key, paper in cols:
            ours = tabs.get(ours_key)
            cells.append(
                (
                    _fmt_num(ours["failures"].get(m)) if ours else "–",
                    _fmt_paper(paper.get("failures", {}).get(m)) if paper is not None else "",
                )
            )
        rows.append((f"Failure mode {m}", cells))
    return {"tier": tier, "columns": [(c, paper is not None) for c, _, paper in cols], "rows": rows}


def _paper_overall(tier: int) -> tuple[float | None, float]:
    """The paper's success and verified-termination rates over a whole tier."""
    if tier == 0:
        k, n = PAPER_TABLES["tier0"]["verified"]
        return None, k / n
    cells = [PAPER_TABLES[f"tier{tier}"][c] for c in Tightness]
    key = "untangled" if tier == 1 else "untangle_2"
    n = sum(c["trials"] for c in cells)
    return sum(c[key][0] for c in cells) / n, sum(c["verified_of_untangled"][0] for c in cells) / n


def charts_of(tabs: dict, rows: list[dict]) -> dict:
    bars = []
    for tier in (0, 1, 2):
        agg = tabs.get("tier0" if tier == 0 else f"tier{tier}_all")
        p_succ, p_ver = _paper_overall(tier)
        succ = None if agg is None else agg["untangled" if tier < 2 else "untangle_2"]
        ver = None if agg is None else agg["verified"]
        series = [("untangled", succ, p_succ)] if tier > 0 else []  # tier 0 starts untangled
        for name, r, paper in [*series, ("verified termination", ver, p_ver)]:
            if r is None:
                r = {"k": 0, "n": 0, "wilson95": [0.0, 0.0]}
            bars.append(charts.RateBar(f"Tier {tier}", name, r["k"], r["n"], r["wilson95"][0], r["wilson95"][1], paper))
    times = [
        r["result"]["time_to_untangle_s"]
        for r in rows
        if r["spec"]["tier"] > 0 and r["result"].get("untangled") and r["result"].get("time_to_untangle_s") is not None
    ]
    counts = {m: sum(m in r["result"].get("failure_modes", []) for r in rows) for m in FAILURE_MODES}
    paper_counts = {
        m: PAPER_TABLES["tier0"]["failures"].get(m, 0)
        + sum(PAPER_TABLES[f"tier{t}"][c]["failures"].get(m, 0) for t in (1, 2) for c in Tightness)
        for m in FAILURE_MODES
    }
    return {
        "rates": charts.rate_chart(
            bars, SERIES_COLOURS, "Success and verified termination per tier (Wilson 95% intervals; dashed: the paper)"
        ),
        "times": charts.histogram(times, "Distribution of time to untangle (tiers 1 and 2)"),
        "failures": charts.count_bars(counts, paper_counts, "Failure-mode counts (dashed: the paper's 36 trials)"),
    }
