"""``sgtm bench trials``: the paper's protocol on the simulator, scored into its three tables with the paper's
numbers beside ours and Wilson 95 % intervals on every rate."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from server.bench import trial_log
from server.core import Tightness, TrialSpec
from server.core.provenance import code_version
from server.jobs.composition import run_sim_trial_sync
from server.jobs.ray_batch import Lost
from server.sgtm.metrics import wilson
from server.sgtm.paper import PAPER_TABLES
from server.sgtm.protocol import protocol, tables
from server.sim.world import world_config_from_env


def run(
    specs: list[TrialSpec],
    workers: int,
    progress: Callable[[dict], None] | None = None,
    log: Path | None = None,
    ray: str | None = None,
) -> tuple[list[dict], list[Lost]]:
    """Run trials in worker processes, or as tasks on the Ray cluster at ``ray`` (``local``: one started here);
    each finished trial is appended to ``log`` (JSON lines) at once. Returns the rows and the trials Ray lost
    (after a retry); lost trials are not logged, so a resume runs them again."""
    rows: list[dict] = []
    if not specs:
        return rows, []
    code = code_version()
    cable_vertices = world_config_from_env().cable.n_vertices

    def finished(row: dict) -> None:
        if code is not None:
            row["code"] = code
        row.setdefault("cable_vertices", cable_vertices)  # the trial's own count when it reported one
        rows.append(row)
        if log is not None:
            trial_log.append(log, row)
        if progress is not None:
            progress(row)

    if ray is not None:
        from server.jobs import ray_batch

        return rows, ray_batch.run(specs, ray, workers, finished)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_sim_trial_sync, s) for s in specs]
        for f in as_completed(futures):
            finished(f.result())
    return rows, []


def _fmt_rate(r: dict) -> str:
    if not r["n"]:
        return "–"
    return f"{r['k']}/{r['n']} [{r['wilson95'][0]:.2f}–{r['wilson95'][1]:.2f}]"


def _fmt_paper(kn: tuple[int, int] | None) -> str:
    if kn is None:
        return "–"
    lo, hi = wilson(*kn)
    return f"{kn[0]}/{kn[1]} [{lo:.2f}–{hi:.2f}]"


def _v(x) -> str:
    return "–" if x is None else f"{x:g}"


def describe(t: dict) -> list[str]:
    """The three tables as text, ours beside the paper's."""
    lines = []
    p = PAPER_TABLES
    if "tier0" in t:
        a, q = t["tier0"], p["tier0"]
        lines += [
            "Tier 0 (no knots)                      ours                         paper",
            f"  untangled detection rate             {_fmt_rate(a['verified']):28} {_fmt_paper(q['verified'])}",
            f"  avg #actions                         {_v(a['mean_actions']):28} {q['mean_actions']}",
            f"  avg detection time (s)               {_v(a['mean_time_to_verify_s']):28} {q['mean_time_to_verify_s']}",
            f"  failures                             {_fails(a):28} {_fails_p(q)}",
            "",
        ]
    for tier, rows in (
        (1, (("untangling success", "untangled"), ("untangled detection (of successes)", "verified_of_untangled"))),
        (
            2,
            (
                ("untangle 1 knot", "untangle_1"),
                ("untangle both knots", "untangle_2"),
                ("untangled detection (of successes)", "verified_of_untangled"),
            ),
        ),
    ):
        for tight in Tightness:
            key = f"tier{tier}_{tight}"
            if key not in t:
                continue
            a, q = t[key], p[f"tier{tier}"][tight]
            lines.append(f"Tier {tier} {tight:5}                            ours                         paper")
            for label, k in rows:
                lines.append(f"  {label:36} {_fmt_rate(a[k]):28} {_fmt_paper(q.get(k))}")
            lines.append(f"  avg #actions                         {_v(a['mean_actions']):28} {q['mean_actions']}")
            if tier == 1:
                lines.append(
                    f"  avg time to untangle (s)             {_v(a['mean_time_to_untangle_s']):28} "
                    f"{q['mean_time_to_untangle_s']}"
                )
            else:
                lines.append(
                    f"  avg time to untangle 1 (s)           {_v(a['mean_time_to_untangle_1_s']):28} "
                    f"{q['mean_time_to_untangle_1_s']}"
                )
                lines.append(
                    f"  avg time to untangle 2 (s)           {_v(a['mean_time_to_untangle_2_s']):28} "
                    f"{q['mean_time_to_untangle_2_s']}"
                )
            lines.append(
                f"  avg untangled-detection time (s)     {_v(a['mean_time_to_verify_s']):28} "
                f"{_v(q['mean_time_to_verify_s'])}"
            )
            lines.append(f"  failures                             {_fails(a):28} {_fails_p(q)}")
            lines.append("")
    for tier in (1, 2):
        a = t.get(f"tier{tier}_all")
        if a:
            lines.append(
                f"Tier {tier} all: untangled {_fmt_rate(a['untangled'])}, "
                f"verified {_fmt_rate(a['verified'])}, false terminations {a['false_terminations']}"
            )
    lines.append(
        f"mean wall time per simulated trial: {t['mean_wall_s_per_trial']} s (sim real-time factor {t['mean_sim_rtf']})"
    )
    return lines


def _fails(a: dict) -> str:
    return " ".join(f"{m}{n}" for m, n in a["failures"].items())


def _fails_p(q: dict) -> str:
    return " ".join(f"{m}{n}" for m, n in q["failures"].items())


__all__ = ["describe", "protocol", "run", "tables"]
