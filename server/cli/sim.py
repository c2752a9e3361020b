"""``sgtm sim scene|probe``, ``sgtm topology``, ``sgtm demo`` and ``sgtm bench sim``: the simulator's commands."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from server.cli.arguments import add_scene_arguments
from server.cli.output import CliError, print_figures, stderr_progress
from server.core import TIERS


def _scene(args: argparse.Namespace) -> int:
    from server.sim import tiers

    progress = None if args.json else stderr_progress
    try:
        state = tiers.generate(
            args.tier,
            args.seed,
            knot=args.knot,
            tightness=args.tightness,
            position=args.position,
            separation=args.separation,
            progress=progress,
        )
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
    scene_files.write_frame(
        out, capture, labels.scene_labels(state.points, state.topology, capture, state.world.cfg.cable)
    )


def _print_scene(summary: dict) -> None:
    topo = summary["topology"]
    spec = summary["spec"]
    knots = ", ".join(f"{k['tightness']} {k['kind']}" for k in spec["knots"]) or "none"
    print(
        f"tier {summary['tier']}  seed {summary['seed']}  knots: {knots}"
        + (f"  position: {spec['position']}" if spec.get("position") else "")
        + (f"  separation: {spec['separation']}" if spec.get("separation") else "")
    )
    print(
        f"cable: {summary['n_vertices']} vertices, {summary['length_m']:.3f} m "
        f"(settled in {summary['sim_time_s']:.2f} s sim, {summary['attempts']} attempt(s))"
    )
    print(
        f"topology: {topo['knot_type']}  |Δ(-1)| = {topo['determinant']}  |Δ(ω)| = {topo['alexander_omega']:.3f}"
        f"  knots: {topo['n_knots']}"
    )
    for a, b, t in topo["intervals"]:
        print(f"  knot {t} on s ∈ [{a:.3f}, {b:.3f}]")
    if "out" in summary:
        print(
            f"wrote {summary['out']}: cable.npy, scene.json, depth.npy, gray.png, points.npy, camera.json, labels.json"
        )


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
            print(
                f"{r['turns']:g} turns, seed {r['seed']}: peak twist {r['twist_stored_rad']:.1f} rad, "
                f"{r['crossings_coiled']} crossings coiled, {r['crossings_dangled']} hanging at 0.45 m "
                f"(loops {'persist' if r['loops_persist'] else 'fall away'}); laid on the table "
                f"{r['twist_laid_rad']:.1f} rad, {kept} kept after 5 s released, {r['crossings_after_table']} "
                f"crossings hanging when picked up again (loops "
                f"{'persist' if r['loops_persist_after_table'] else 'fall away'})"
            )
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
            print(
                f"{name}: {result['knot_type']} (|Δ(-1)| = {result['determinant']}, "
                f"|Δ(ω)| = {result['alexander_omega']:.3f}); knots: {ivs}",
                flush=True,
            )
    return 1 if failed else 0


def _bench_sim(args: argparse.Namespace) -> int:
    from server.bench import sim as bench

    return print_figures(bench.run(progress=not args.json), bench.describe, args.json)


def _demo(args: argparse.Namespace) -> int:
    """`sgtm demo`: one tier-1 start state, its camera frame and labels, written to a folder (no service)."""
    from server.sim import tiers

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="sgtm-demo-"))
    print(f"building a tier-1 start state (seed {args.seed}) ...", flush=True)
    state = tiers.generate(1, args.seed, progress=stderr_progress)
    _write_scene_folder(out, state)
    summary = state.summary()
    summary["out"] = str(out)
    _print_scene(summary)
    return 0


def _frames(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from server.jobs import frame_dataset

    bar = tqdm(desc="scenes", unit="scene", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        summary = frame_dataset.write(
            args.out, args.n, args.tiers, args.seed, args.renders, args.workers, progress=progress
        )
    except ValueError as e:
        raise CliError(str(e)) from None
    finally:
        bar.close()
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{summary['images']} images of {summary['scenes']} scenes in {summary['coco']}")
        for f in summary["failed"]:
            print(f"skipped: {f}")
    return 0


def register(sub, bench) -> None:
    """The subcommands of this domain, under ``sgtm`` (``sub``) and ``sgtm bench`` (``bench``)."""
    sim = sub.add_parser("sim", help="simulator commands").add_subparsers(dest="sim_command", required=True)
    sc = sim.add_parser("scene", help="build and settle a start state of the paper's tiers")
    add_scene_arguments(sc)
    sc.add_argument("--out", help="folder for cable.npy, scene.json and the camera frame with its labels")
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    sc.set_defaults(func=_scene)

    pr = sim.add_parser("probe", help="fidelity probe: twisted loops (paper failure mode C)")
    pr.add_argument("--turns", type=float, nargs="+", default=[0.0, 3.0, 6.0])
    pr.add_argument("--seeds", type=int, default=1, help="seeds 0..K-1 per turn count (where the stretch is)")
    pr.add_argument(
        "--without-spin-friction",
        action="store_true",
        help="switch off the contacts' resistance to the rod's spin (for comparison)",
    )
    pr.add_argument("--json", action="store_true")
    pr.set_defaults(func=_probe)

    tp = sub.add_parser("topology", help="knot type and knot intervals of saved cables")
    tp.add_argument("files", nargs="+", help=".npy (N x 3) or .json ([[x, y, z], ...]) files")
    tp.add_argument("--json", action="store_true", help="one JSON object per file, one per line")
    tp.set_defaults(func=_topology)

    bs = bench.add_parser("sim", help="physics real-time factor, topology and start-state timings")
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=_bench_sim)

    fr = sim.add_parser("frames", help="simulated training frames with ground truth, as a COCO dataset")
    fr.add_argument("--n", type=int, required=True, help="scenes (every third a physical-tracing view)")
    fr.add_argument("--tiers", type=int, nargs="+", default=[0, 1, 2], choices=TIERS)
    fr.add_argument("--seed", type=int, default=0)
    fr.add_argument(
        "--renders", type=int, default=3, help="renderings of each scene, domain-randomised after the first"
    )
    fr.add_argument("--workers", type=int, default=2)
    fr.add_argument("--out", type=Path, required=True, help="folder; frames already there are kept")
    fr.add_argument("--json", action="store_true")
    fr.set_defaults(func=_frames)
    demo = sub.add_parser("demo", help="build a tier-1 start state and write it to a folder")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--out")
    demo.set_defaults(func=_demo)
