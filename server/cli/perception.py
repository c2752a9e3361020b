"""``sgtm perceive`` and ``sgtm bench perception``: perception on capture folders and its benchmark."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from server.cli.arguments import add_model_argument, model_refs
from server.cli.output import CliError, print_figures, step_bar


def _perceive(args: argparse.Namespace) -> int:
    from server.jobs.composition import perception_for
    from server.vision import capture_folder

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
            result = perception_for(args.backend, model_refs(args.model)).perceive(frame).to_dict()
    except (capture_folder.CaptureFolderError, ValueError) as e:
        raise CliError(str(e)) from e
    if args.json:
        print(json.dumps(result))
    else:
        eps = result["endpoints"]
        print(
            f"{len(eps)} endpoint(s): "
            + (", ".join(f"({e['px'][0]:.0f}, {e['px'][1]:.0f}) {e['score']:.2f}" for e in eps) or "none")
        )
        print(f"{len(result['knots'])} knot(s):")
        for k in result["knots"]:
            b = k["box"]
            print(
                f"  {k['class']} [{b[0]:.0f}, {b[1]:.0f}, {b[2]:.0f}, {b[3]:.0f}] score {k['score']:.2f} "
                f"pull points {k['pull_points']}"
            )
        if "timing_ms" in result:
            print("timing (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in result["timing_ms"].items()))
    return 0


def _bench_perception(args: argparse.Namespace) -> int:
    from server.bench import perception

    with step_bar(not args.json, "perception bench", args.n + 4 * args.views) as step:
        figures = perception.run(
            args.n, args.seed, args.backend, args.views, progress=step, models=model_refs(args.model)
        )
    return print_figures(figures, perception.describe, args.json)


def _bench_nets(args: argparse.Namespace) -> int:
    from server.bench import nets

    with step_bar(not args.json, "networks", unit="net") as step:
        figures = nets.run(args.repeats, args.threads, progress=step)
    return print_figures(figures, nets.describe, args.json)


def _bench_pullpoints(args: argparse.Namespace) -> int:
    from server.bench import pullpoints

    sources = tuple(args.sources)
    with step_bar(not args.json, "separations", args.seeds * len(sources), unit="run") as step:
        figures = pullpoints.run(
            args.seeds, args.first_seed, tuple(args.knots), sources, models=model_refs(args.model), progress=step
        )
    return print_figures(figures, pullpoints.describe, args.json)


def register(sub, bench) -> None:
    """The subcommands of this domain, under ``sgtm`` (``sub``) and ``sgtm bench`` (``bench``)."""
    bp = bench.add_parser("perception", help="detection precision/recall, stop-condition confusion, timings")
    bp.add_argument("--n", type=int, required=True, help="number of scenes (tiers 0, 1, 2 in turn)")
    bp.add_argument("--seed", type=int, required=True)
    bp.add_argument("--backend", choices=("classical", "oracle", "learned"), default="classical")
    add_model_argument(bp)
    bp.add_argument("--views", type=int, default=2, help="simulated tracing views per kind (knot, loop, ...)")
    bp.add_argument("--json", action="store_true")
    bp.set_defaults(func=_bench_perception)
    bn = bench.add_parser("nets", help="forward-pass time of each perception network and of a learned perceive step")
    bn.add_argument("--repeats", type=int, default=5)
    bn.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    bn.add_argument("--json", action="store_true")
    bn.set_defaults(func=_bench_nets)

    pc = sub.add_parser("perceive", help="endpoints and knots in a capture folder")
    pc.add_argument("dir", help="folder with depth.npy, gray.png, points.npy, camera.json (labels.json)")
    pc.add_argument("--backend", choices=("classical", "oracle", "learned"), default="classical")
    add_model_argument(pc)
    pc.add_argument("--labels", action="store_true", help="print the ground truth (labels.json) instead")
    pc.add_argument("--json", action="store_true")
    pc.set_defaults(func=_perceive)
    bpp = bench.add_parser(
        "pullpoints", help="dual-cage separations of a loose knot from oracle, analytic and learned pull points"
    )
    bpp.add_argument("--seeds", type=int, default=8, help="start states, knot kinds in turn (default 8)")
    bpp.add_argument("--first-seed", type=int, default=0)
    bpp.add_argument("--knots", nargs="+", default=["overhand", "figure8"], choices=("overhand", "figure8"))
    bpp.add_argument(
        "--sources", nargs="+", default=["oracle", "analytic", "learned"], choices=("oracle", "analytic", "learned")
    )
    add_model_argument(bpp)
    bpp.add_argument("--json", action="store_true")
    bpp.set_defaults(func=_bench_pullpoints)
