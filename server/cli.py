"""The ``sgtm`` command line: simulated scenes, knot topology of saved cables, benchmarks and the demo."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from server.cli_error import CliError
from server.service_cli import add_service_commands


def _scene(args: argparse.Namespace) -> int:
    from server.sim import tiers

    progress = None if args.json else _stderr_progress
    try:
        state = tiers.generate(args.tier, args.seed, knot=args.knot, tightness=args.tightness,
                               position=args.position, separation=args.separation, progress=progress)
    except ValueError as e:
        raise CliError(str(e)) from e
    except tiers.StartStateError as e:
        raise CliError(str(e)) from e
    summary = state.summary()
    if args.out:
        out = Path(args.out)
        _write_scene_folder(out, state)
        summary["out"] = str(out)
    if args.json:
        print(json.dumps(summary))
    else:
        _print_scene(summary)
    return 0


def _write_scene_folder(out: Path, state) -> None:
    """Start state plus one overhead frame with its ground-truth labels."""
    from server.sim import labels, scene_files
    from server.sim.render import Renderer

    scene_files.write_scene(out, state)
    capture = Renderer().render_world(state.world)
    scene_files.write_frame(out, capture, labels.scene_labels(state.points, state.topology, capture,
                                                              state.world.cfg.cable))


def _perceive(args: argparse.Namespace) -> int:
    from server.vision import capture_folder
    from server.vision.backends import make

    folder = Path(args.dir)
    try:
        if args.labels:
            gt, _ = capture_folder.load_labels(folder)
            result = gt.to_dict()
            result.pop("timing_ms", None)
        else:
            frame = capture_folder.load_frame(folder)
            if args.backend == "oracle":
                _, raw = capture_folder.load_labels(folder)
                frame = type(frame)(frame.depth, frame.gray, frame.points, frame.camera, raw)
            result = make(args.backend).perceive(frame).to_dict()
    except capture_folder.CaptureFolderError as e:
        raise CliError(str(e)) from e
    if args.json:
        print(json.dumps(result))
    else:
        eps = result["endpoints"]
        print(f"{len(eps)} endpoint(s): " + (", ".join(f"({e['px'][0]:.0f}, {e['px'][1]:.0f}) {e['score']:.2f}"
                                                          for e in eps) or "none"))
        print(f"{len(result['knots'])} knot(s):")
        for k in result["knots"]:
            b = k["box"]
            print(f"  {k['class']} [{b[0]:.0f}, {b[1]:.0f}, {b[2]:.0f}, {b[3]:.0f}] score {k['score']:.2f} "
                  f"pull points {k['pull_points']}")
        if "timing_ms" in result:
            print("timing (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in result["timing_ms"].items()))
    return 0


def _bench_perception(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from server.bench import perception

    total = args.n + 4 * args.views
    bar = None if args.json else tqdm(total=total, desc="perception bench", unit="step", file=sys.stderr)

    def step(msg: str) -> None:
        if bar is not None:
            bar.set_postfix_str(msg)
            bar.update(1)

    try:
        figures = perception.run(args.n, args.seed, args.backend, args.views, progress=step)
    except ValueError as e:
        raise CliError(str(e)) from e
    finally:
        if bar is not None:
            bar.close()
    return _print_figures(figures, perception.describe, args.json)


def _print_figures(figures: dict, describe, as_json: bool) -> int:
    """A benchmark's figures: one JSON object, or its human-readable lines."""
    if as_json:
        print(json.dumps(figures))
    else:
        for line in describe(figures):
            print(line)
    return 0


def _stderr_progress(attempt: int, total: int, note: str) -> None:
    print(f"  attempt {attempt}/{total}: {note}", file=sys.stderr, flush=True)


def _print_scene(summary: dict) -> None:
    topo = summary["topology"]
    spec = summary["spec"]
    knots = ", ".join(f"{k['tightness']} {k['kind']}" for k in spec["knots"]) or "none"
    print(f"tier {summary['tier']}  seed {summary['seed']}  knots: {knots}"
          + (f"  position: {spec['position']}" if spec.get("position") else "")
          + (f"  separation: {spec['separation']}" if spec.get("separation") else ""))
    print(f"cable: {summary['n_vertices']} vertices, {summary['length_m']:.3f} m "
          f"(settled in {summary['sim_time_s']:.2f} s sim, {summary['attempts']} attempt(s))")
    print(f"topology: {topo['knot_type']}  |Δ(-1)| = {topo['determinant']}  |Δ(ω)| = {topo['alexander_omega']:.3f}"
          f"  knots: {topo['n_knots']}")
    for a, b, t in topo["intervals"]:
        print(f"  knot {t} on s ∈ [{a:.3f}, {b:.3f}]")
    if "out" in summary:
        print(f"wrote {summary['out']}: cable.npy, scene.json, depth.npy, gray.png, points.npy, camera.json, "
              "labels.json")


def _load_curve(path: Path) -> np.ndarray:
    if not path.exists():
        raise ValueError("no such file")
    if path.suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as e:  # numpy raises several types for corrupt files
            raise ValueError(f"unreadable .npy file ({e.__class__.__name__})") from e
    elif path.suffix == ".json":
        try:
            arr = np.asarray(json.loads(path.read_text()), dtype=np.float64)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"invalid JSON ({e})") from e
        except (TypeError, ValueError) as e:
            raise ValueError("JSON must be a list of [x, y, z] points") from e
    else:
        raise ValueError(f"unsupported file type {path.suffix or '(none)'}; expected .npy or .json")
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"expected numbers, got dtype {arr.dtype}")
    return arr


def _probe(args: argparse.Namespace) -> int:
    from server.sim import probes
    from server.sim.torsion import TorsionConfig
    from server.sim.world import WorldConfig

    if args.seeds < 1:
        raise CliError(f"--seeds must be at least 1, got {args.seeds}")
    cfg = WorldConfig(torsion=TorsionConfig(enabled=not args.without_spin_friction))
    results = []
    for turns in args.turns:
        for seed in range(args.seeds):
            if not args.json:
                print(f"twisting {turns:g} turns, seed {seed} ...", file=sys.stderr, flush=True)
            results.append(probes.twisted_loop(turns, seed, cfg).to_dict())
    if args.json:
        print(json.dumps(results))
    else:
        for r in results:
            kept = "–" if r["twist_retained_on_table"] is None else f"{100 * r['twist_retained_on_table']:.0f} %"
            print(f"{r['turns']:g} turns, seed {r['seed']}: peak twist {r['twist_stored_rad']:.1f} rad, "
                  f"{r['crossings_coiled']} crossings coiled, {r['crossings_dangled']} hanging at 0.45 m "
                  f"(loops {'persist' if r['loops_persist'] else 'fall away'}); laid on the table "
                  f"{r['twist_laid_rad']:.1f} rad, {kept} kept after 5 s released, {r['crossings_after_table']} "
                  f"crossings hanging when picked up again (loops "
                  f"{'persist' if r['loops_persist_after_table'] else 'fall away'})")
    return 0


def _topology(args: argparse.Namespace) -> int:
    from server.sim import topology

    failed = 0
    for name in args.files:
        path = Path(name)
        try:
            pts = topology.validate_curve(_load_curve(path))
            result = {"file": name, **topology.analyze(pts).to_dict()}
        except ValueError as e:
            print(f"sgtm topology: {name}: {e}", file=sys.stderr)
            failed += 1
            continue
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            ivs = ", ".join(f"[{a:.3f}, {b:.3f}] {t}" for a, b, t in result["intervals"]) or "none"
            print(f"{name}: {result['knot_type']} (|Δ(-1)| = {result['determinant']}, "
                  f"|Δ(ω)| = {result['alexander_omega']:.3f}); knots: {ivs}", flush=True)
    return 1 if failed else 0


def _bench_sim(args: argparse.Namespace) -> int:
    from server.sim import bench

    return _print_figures(bench.run(progress=not args.json), bench.describe, args.json)


def _demo(args: argparse.Namespace) -> int:
    """Until the service exists, ``make run`` builds a tier-1 start state and writes it to a folder."""
    from server.sim import tiers

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="sgtm-demo-"))
    print(f"building a tier-1 start state (seed {args.seed}) ...", flush=True)
    state = tiers.generate(1, args.seed, progress=_stderr_progress)
    _write_scene_folder(out, state)
    summary = state.summary()
    summary["out"] = str(out)
    _print_scene(summary)
    return 0


def _trial_spec(args: argparse.Namespace):
    from server.sgtm.policy import POLICIES
    from server.sgtm.trial import TrialSpec
    from server.vision.backends import BACKENDS

    if args.policy not in POLICIES:
        raise CliError(f"unknown policy {args.policy!r}; choose from {', '.join(sorted(POLICIES))}")
    if args.perception not in BACKENDS:
        raise CliError(f"unknown perception backend {args.perception!r}; choose from {', '.join(sorted(BACKENDS))}")
    if args.time_cap is not None and args.time_cap <= 0:
        raise CliError(f"--time-cap must be positive, got {args.time_cap}")
    return TrialSpec(tier=args.tier, seed=args.seed, knot=args.knot, tightness=args.tightness,
                     position=args.position, separation=args.separation, policy=args.policy,
                     perception=args.perception, time_cap_s=args.time_cap)


def _trial(args: argparse.Namespace) -> int:
    import asyncio

    from tqdm import tqdm

    from server.sgtm.config import SGTMConfig
    from server.sgtm.sim_trial import run_sim_trial
    from server.sim.tiers import StartStateError

    spec = _trial_spec(args)
    cap = spec.time_cap_s or SGTMConfig().caps.for_tier(spec.tier)
    bar = tqdm(total=round(cap), unit="s", desc="trial clock", file=sys.stderr, disable=args.json,
               bar_format="{desc} {n_fmt}/{total_fmt} s |{bar}| {postfix}")

    def on_event(ev) -> None:
        bar.n = min(round(ev.t), bar.total)
        if ev.type == "action_started":
            bar.set_postfix_str(f"{ev.index + 1}: {ev.primitive}")
        bar.refresh()

    out = Path(args.out) if args.out else None
    try:
        run = asyncio.run(run_sim_trial(spec, out=out, on_event=on_event))
    except (ValueError, StartStateError) as e:
        raise CliError(str(e)) from e
    finally:
        bar.close()
    r = run.result
    d = r.to_dict()
    keys = ("untangled", "terminated", "termination_correct", "false_termination", "actions",
            "time_to_untangle_s", "time_to_terminate_s", "knots_untangled", "failure_modes", "sim_rtf",
            "action_mix", "wall_profile")
    if args.json:
        print(json.dumps({**{k: d[k] for k in keys}, "reason": r.reason, "duration_s": d["duration_s"],
                          "wall_s": d["wall_s"], **({"out": str(out)} if out else {})}))
    else:
        print(f"tier {spec.tier} seed {spec.seed}: {r.reason} after {r.duration_s:.0f} s of trial time, "
              f"{r.actions} actions ({r.wall_s:.0f} s wall, real-time factor {r.sim_rtf:.2f})")
        print(f"  untangled {r.untangled} (at {d['time_to_untangle_s']} s), terminated {r.terminated}, "
              f"correct {r.termination_correct}, knots untangled {r.knots_untangled}/{r.knots_initial}, "
              f"failure modes {' '.join(r.failure_modes) or '-'}")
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

    try:
        tiers = sorted({int(t) for t in args.tiers.split(",")})
    except ValueError as e:
        raise CliError(f"--tiers must be comma-separated tier numbers, got {args.tiers!r}") from e
    if not set(tiers) <= {0, 1, 2}:
        raise CliError(f"tiers must be 0, 1 or 2, got {args.tiers}")
    if args.per_tier < 1 or args.workers < 1:
        raise CliError("--per-tier and --workers must be at least 1")
    ns = argparse.Namespace(policy=args.policy, perception=args.perception, time_cap=args.time_cap, tier=0,
                            seed=0, knot=None, tightness=None, position=None, separation=None)
    _trial_spec(ns)  # validates the policy and the perception backend
    specs = trials.protocol(tiers, args.per_tier, args.seed, args.policy, args.perception, args.time_cap)
    log = Path(args.log) if args.log else None
    if args.resume and log is None:
        raise CliError("--resume needs --log FILE: the log says which trials are done")
    try:
        if args.resume and trial_log.drop_torn_tail(log):
            print(f"{log}: dropped an unfinished last line (the run was interrupted while writing it)", file=sys.stderr)
        done = trial_log.read(log) if log is not None else []
    except (trial_log.TrialLogError, OSError) as e:
        raise CliError(str(e)) from e
    if done and not args.resume:
        raise CliError(f"{log} already holds {len(done)} trials: add --resume to run only the missing ones, or "
                       "log to another file")
    other = {(r["spec"].get("policy"), r["spec"].get("perception")) for r in done} - {(args.policy,
                                                                                         args.perception)}
    if other:
        p, b = sorted(other, key=str)[0]
        raise CliError(f"{log} holds trials of policy {p!r} with perception {b!r}; resume it with those, or log "
                       "to another file")
    todo = trial_log.pending(specs, done)
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), unit="trial", desc="protocol", file=sys.stderr)

    def progress(row: dict) -> None:
        r = row["result"]
        bar.set_postfix_str(f"T{row['spec']['tier']} s{row['spec']['seed']}: {r['reason']}")
        bar.update(1)

    try:
        rows = trials.run(todo, args.workers, progress, log)
    finally:
        bar.close()
    t = trials.tables(done + rows)  # the whole log
    if args.json:
        print(json.dumps(t))
    else:
        print("\n".join(trials.describe(t)))
    return 0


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
    return _print_figures(report.report(rows), report.describe, args.json)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sgtm", description="SGTM cable untangling: simulator and tools.")
    sub = p.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("sim", help="simulator commands").add_subparsers(dest="sim_command", required=True)
    sc = sim.add_parser("scene", help="build and settle a start state of the paper's tiers")
    sc.add_argument("--tier", type=int, required=True, choices=(0, 1, 2))
    sc.add_argument("--seed", type=int, required=True)
    sc.add_argument("--knot", choices=("overhand", "figure8"))
    sc.add_argument("--tightness", choices=("loose", "dense"))
    sc.add_argument("--position", choices=("side", "mid", "center"))
    sc.add_argument("--separation", choices=("near", "far"))
    sc.add_argument("--out", help="folder for cable.npy, scene.json and the camera frame with its labels")
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    sc.set_defaults(func=_scene)

    pr = sim.add_parser("probe", help="fidelity probe: twisted loops (paper failure mode C)")
    pr.add_argument("--turns", type=float, nargs="+", default=[0.0, 3.0, 6.0])
    pr.add_argument("--seeds", type=int, default=1, help="seeds 0..K-1 per turn count (where the stretch is)")
    pr.add_argument("--without-spin-friction", action="store_true",
                    help="switch off the contacts' resistance to the rod's spin (for comparison)")
    pr.add_argument("--json", action="store_true")
    pr.set_defaults(func=_probe)

    tp = sub.add_parser("topology", help="knot type and knot intervals of saved cables")
    tp.add_argument("files", nargs="+", help=".npy (N x 3) or .json ([[x, y, z], ...]) files")
    tp.add_argument("--json", action="store_true", help="one JSON object per file, one per line")
    tp.set_defaults(func=_topology)

    bench = sub.add_parser("bench", help="benchmarks").add_subparsers(dest="bench_command", required=True)
    bs = bench.add_parser("sim", help="physics real-time factor, topology and start-state timings")
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=_bench_sim)

    bp = bench.add_parser("perception", help="detection precision/recall, stop-condition confusion, timings")
    bp.add_argument("--n", type=int, required=True, help="number of scenes (tiers 0, 1, 2 in turn)")
    bp.add_argument("--seed", type=int, required=True)
    bp.add_argument("--backend", choices=("classical", "oracle"), default="classical")
    bp.add_argument("--views", type=int, default=2, help="simulated tracing views per kind (knot, loop, ...)")
    bp.add_argument("--json", action="store_true")
    bp.set_defaults(func=_bench_perception)

    bt = bench.add_parser("trials", help="the paper's protocol: tiers x trials, tables beside the paper's")
    bt.add_argument("--tiers", default="0,1,2")
    bt.add_argument("--per-tier", type=int, default=12, help="trials per tier (the paper ran 12)")
    bt.add_argument("--seed", type=int, default=0)
    bt.add_argument("--policy", default="sgtm1")
    bt.add_argument("--perception", default="classical")
    bt.add_argument("--workers", type=int, default=2, help="worker processes")
    bt.add_argument("--time-cap", type=float, help="override the paper's per-tier caps (s of trial time)")
    bt.add_argument("--log", help="append each finished trial to this JSON-lines file")
    bt.add_argument("--resume", action="store_true",
                    help="run only the trials not yet in --log (same spec and seed); the tables cover the whole log")
    bt.add_argument("--json", action="store_true")
    bt.set_defaults(func=_bench_trials)

    trs = sub.add_parser("trials", help="protocol logs").add_subparsers(dest="trials_command", required=True)
    rp = trs.add_parser("report", help="where a log's actions and trial time went, per primitive and cause")
    rp.add_argument("log", help="a JSON-lines log written by `sgtm bench trials --log`")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=_trials_report)

    tr = sub.add_parser("trial", help="run one SGTM trial on the simulator")
    tr.add_argument("--tier", type=int, required=True, choices=(0, 1, 2))
    tr.add_argument("--seed", type=int, required=True)
    tr.add_argument("--knot", choices=("overhand", "figure8"))
    tr.add_argument("--tightness", choices=("loose", "dense"))
    tr.add_argument("--position", choices=("side", "mid", "center"))
    tr.add_argument("--separation", choices=("near", "far"))
    tr.add_argument("--policy", default="sgtm1")
    tr.add_argument("--perception", default="classical", help="classical | oracle")
    tr.add_argument("--time-cap", type=float, help="override the paper's cap for the tier (s of trial time)")
    tr.add_argument("--out", help="folder for events.jsonl and the frames")
    tr.add_argument("--json", action="store_true", help="print the result as one JSON object")
    tr.set_defaults(func=_trial)

    pc = sub.add_parser("perceive", help="endpoints and knots in a capture folder")
    pc.add_argument("dir", help="folder with depth.npy, gray.png, points.npy, camera.json (labels.json)")
    pc.add_argument("--backend", choices=("classical", "oracle"), default="classical")
    pc.add_argument("--labels", action="store_true", help="print the ground truth (labels.json) instead")
    pc.add_argument("--json", action="store_true")
    pc.set_defaults(func=_perceive)

    demo = sub.add_parser("demo", help="build a tier-1 start state and write it to a folder")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--out")
    demo.set_defaults(func=_demo)

    add_service_commands(sub, bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except CliError as e:
        print(f"sgtm: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sgtm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
