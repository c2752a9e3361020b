"""``sgtm trial``, ``sgtm bench trials`` and ``sgtm trials report``: SGTM trials on the simulator, the paper's
protocol and its logs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from server.cli.arguments import add_model_argument, add_scene_arguments, model_refs
from server.cli.output import CliError, print_figures


def _trial_spec(args: argparse.Namespace):
    from server.core import TrialSpec
    from server.sgtm.policy import POLICIES
    from server.vision.backends import BACKENDS

    if args.policy not in POLICIES:
        raise CliError(f"unknown policy {args.policy!r}; choose from {', '.join(sorted(POLICIES))}")
    if args.perception not in BACKENDS:
        raise CliError(f"unknown perception backend {args.perception!r}; choose from {', '.join(sorted(BACKENDS))}")
    if args.time_cap is not None and args.time_cap <= 0:
        raise CliError(f"--time-cap must be positive, got {args.time_cap}")
    return TrialSpec(
        tier=args.tier,
        seed=args.seed,
        knot=args.knot,
        tightness=args.tightness,
        position=args.position,
        separation=args.separation,
        policy=args.policy,
        perception=args.perception,
        time_cap_s=args.time_cap,
    )


def _trial(args: argparse.Namespace) -> int:
    import asyncio

    from tqdm import tqdm

    from server.jobs.composition import TrialSinks, run_sim_trial
    from server.sgtm.config import SGTMConfig
    from server.sim.tiers import StartStateError

    spec = _trial_spec(args)
    cap = spec.time_cap_s or SGTMConfig().caps.for_tier(spec.tier)
    bar = tqdm(
        total=round(cap),
        unit="s",
        desc="trial clock",
        file=sys.stderr,
        disable=args.json,
        bar_format="{desc} {n_fmt}/{total_fmt} s |{bar}| {postfix}",
    )

    def on_event(ev) -> None:
        bar.n = min(round(ev.t), bar.total)
        if ev.type == "action_started":
            bar.set_postfix_str(f"{ev.index + 1}: {ev.primitive}")
        bar.refresh()

    out = Path(args.out) if args.out else None
    models = model_refs(args.model)
    try:
        run = asyncio.run(run_sim_trial(spec, TrialSinks(record_to=out, on_event=on_event), models=models))
    except (ValueError, StartStateError) as e:
        raise CliError(str(e)) from e
    finally:
        bar.close()
    r = run.result
    d = r.to_dict()
    keys = (
        "untangled",
        "terminated",
        "termination_correct",
        "false_termination",
        "actions",
        "time_to_untangle_s",
        "time_to_terminate_s",
        "knots_untangled",
        "failure_modes",
        "sim_rtf",
        "action_mix",
        "wall_profile",
    )
    if args.json:
        print(
            json.dumps(
                {
                    **{k: d[k] for k in keys},
                    "reason": r.reason,
                    "duration_s": d["duration_s"],
                    "wall_s": d["wall_s"],
                    **({"out": str(out)} if out else {}),
                }
            )
        )
    else:
        print(
            f"tier {spec.tier} seed {spec.seed}: {r.reason} after {r.duration_s:.0f} s of trial time, "
            f"{r.actions} actions ({r.wall_s:.0f} s wall, real-time factor {r.sim_rtf:.2f})"
        )
        print(
            f"  untangled {r.untangled} (at {d['time_to_untangle_s']} s), terminated {r.terminated}, "
            f"correct {r.termination_correct}, knots untangled {r.knots_untangled}/{r.knots_initial}, "
            f"failure modes {' '.join(r.failure_modes) or '-'}"
        )
        mix = r.action_mix
        counts = ", ".join(f"{p} {v['count']}" for p, v in mix["per_primitive"].items() if v["count"])
        shakes = ", ".join(f"{c} {n}" for c, n in mix["recovery_shakes"].items() if n) or "none"
        print(f"  actions: {counts or 'none'}; recovery shakes: {shakes}; table re-grasps {mix['table_regrasps']}")
        if out:
            print(f"  events and frames in {out}")
    return 0


def _bench_trials(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from server.bench import trial_log, trials
    from server.jobs.ray_batch import RayUnavailable

    try:
        tiers = sorted({int(t) for t in args.tiers.split(",")})
    except ValueError as e:
        raise CliError(f"--tiers must be comma-separated tier numbers, got {args.tiers!r}") from e
    if not set(tiers) <= {0, 1, 2}:
        raise CliError(f"tiers must be 0, 1 or 2, got {args.tiers}")
    if args.per_tier < 1 or args.workers < 1:
        raise CliError("--per-tier and --workers must be at least 1")
    ns = argparse.Namespace(
        policy=args.policy,
        perception=args.perception,
        time_cap=args.time_cap,
        tier=0,
        seed=0,
        knot=None,
        tightness=None,
        position=None,
        separation=None,
    )
    _trial_spec(ns)  # validates the policy and the perception backend
    specs = trials.protocol(tiers, args.per_tier, args.seed, args.policy, args.perception, args.time_cap)
    log = Path(args.log) if args.log else None
    if args.resume and log is None:
        raise CliError("--resume needs --log FILE: the log says which trials are done")
    try:
        if args.resume and log is not None and trial_log.drop_torn_tail(log):
            print(f"{log}: dropped an unfinished last line (the run was interrupted while writing it)", file=sys.stderr)
        done = trial_log.read(log) if log is not None else []
    except (trial_log.TrialLogError, OSError) as e:
        raise CliError(str(e)) from e
    if done and not args.resume:
        raise CliError(
            f"{log} already holds {len(done)} trials: add --resume to run only the missing ones, or log to another file"
        )
    other = {(r["spec"].get("policy"), r["spec"].get("perception")) for r in done} - {(args.policy, args.perception)}
    if other:
        p, b = sorted(other, key=str)[0]
        raise CliError(
            f"{log} holds trials of policy {p!r} with perception {b!r}; resume it with those, or log to another file"
        )
    from server.sim.world import CABLE_VERTICES_ENV, WorldConfig, world_config_from_env

    try:
        vertices = world_config_from_env().cable.n_vertices
    except ValueError as e:
        raise CliError(str(e)) from e
    default = WorldConfig().cable.n_vertices
    logged = {r.get("cable_vertices", default) for r in done} - {vertices}
    if logged:
        raise CliError(
            f"{log} holds trials on a {min(logged)}-vertex cable and {CABLE_VERTICES_ENV} gives {vertices}; "
            "resume it with the same cable, or log to another file"
        )
    if vertices != default:
        print(
            f"note: {CABLE_VERTICES_ENV}={vertices}: a coarser cable than the protocol's {default} vertices, "
            "on which tight knots can slip through; these are not the protocol's figures",
            file=sys.stderr,
        )
    todo = trial_log.pending(specs, done)
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), unit="trial", desc="protocol", file=sys.stderr)

    def progress(row: dict) -> None:
        r = row["result"]
        bar.set_postfix_str(f"T{row['spec']['tier']} s{row['spec']['seed']}: {r['reason']}")
        bar.update(1)

    try:
        rows, lost = trials.run(todo, args.workers, progress, log, ray=args.ray)
    except RayUnavailable as e:
        raise CliError(str(e)) from e
    finally:
        bar.close()
    for gone in lost:
        s = gone.spec
        print(
            f"interrupted: tier {s.tier} seed {s.seed} was lost twice on Ray ({gone.error}); --resume reruns it",
            file=sys.stderr,
        )
    t = trials.tables(done + rows)  # the whole log
    if args.json:
        print(json.dumps(t))
    else:
        print("\n".join(trials.describe(t)))
    return 1 if lost else 0


def _trials_report(args: argparse.Namespace) -> int:
    from server.bench import report, trial_log

    path = Path(args.log)
    if not path.is_file():
        raise CliError(f"{path}: no such log file")
    try:
        rows = trial_log.read(path)
    except (trial_log.TrialLogError, OSError) as e:
        raise CliError(str(e)) from e
    if not rows:
        raise CliError(f"{path} holds no finished trials")
    return print_figures(report.report(rows), report.describe, args.json)


def register(sub, bench) -> None:
    """The subcommands of this domain, under ``sgtm`` (``sub``) and ``sgtm bench`` (``bench``)."""
    bt = bench.add_parser("trials", help="the paper's protocol: tiers x trials, tables beside the paper's")
    bt.add_argument("--tiers", default="0,1,2")
    bt.add_argument("--per-tier", type=int, default=12, help="trials per tier (the paper ran 12)")
    bt.add_argument("--seed", type=int, default=0)
    bt.add_argument("--policy", default="sgtm1")
    bt.add_argument("--perception", default="classical")
    bt.add_argument("--workers", type=int, default=2, help="worker processes (with --ray local: the cluster's CPUs)")
    bt.add_argument(
        "--ray",
        metavar="ADDRESS|local",
        help="run each trial as a Ray task on the cluster at ADDRESS, or on one started here (pip install 'sgtm[ray]')",
    )
    bt.add_argument("--time-cap", type=float, help="override the paper's per-tier caps (s of trial time)")
    bt.add_argument("--log", help="append each finished trial to this JSON-lines file")
    bt.add_argument(
        "--resume",
        action="store_true",
        help="run only the trials not yet in --log (same spec and seed); the tables cover the whole log",
    )
    bt.add_argument("--json", action="store_true")
    bt.set_defaults(func=_bench_trials)

    trs = sub.add_parser("trials", help="protocol logs").add_subparsers(dest="trials_command", required=True)
    rp = trs.add_parser("report", help="where a log's actions and trial time went, per primitive and cause")
    rp.add_argument("log", help="a JSON-lines log written by `sgtm bench trials --log`")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=_trials_report)

    tr = sub.add_parser("trial", help="run one SGTM trial on the simulator")
    add_scene_arguments(tr)
    tr.add_argument("--policy", default="sgtm1")
    tr.add_argument("--perception", default="classical", help="classical | oracle | learned")
    add_model_argument(tr)
    tr.add_argument("--time-cap", type=float, help="override the paper's cap for the tier (s of trial time)")
    tr.add_argument("--out", help="folder for events.jsonl and the frames")
    tr.add_argument("--json", action="store_true", help="print the result as one JSON object")
    tr.set_defaults(func=_trial)
