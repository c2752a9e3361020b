"""``sgtm train endpoints|knots|pullpoints``: train a perception network from a label set or an exported COCO
file, with a progress bar; rerun with the same ``--out`` to resume from its checkpoint."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from server.cli.arguments import add_db_arguments, service_settings
from server.cli.output import CliError

ROLES = ("endpoints", "knots", "pullpoints")


def _samples(args: argparse.Namespace):
    from server.vision.learned.data import load_coco

    if args.data is not None:
        return load_coco(args.data, args.images)
    from server.db.engine import make_engine, make_sessionmaker
    from server.db.migrate import current, head
    from server.jobs.training_data import label_set_samples

    settings = service_settings(args)
    try:
        rev = current(settings.db_url)
    except (OSError, ConnectionError) as e:
        raise CliError(f"cannot reach the database: {e}") from None
    if rev != head():
        raise CliError(f"the database {settings.db_url} is not at the current schema ({rev}); run `sgtm db upgrade`")

    async def go():
        engine = make_engine(settings.db_url)
        try:
            return await label_set_samples(make_sessionmaker(engine), settings.data_dir, args.label_set)
        finally:
            await engine.dispose()

    try:
        return asyncio.run(go())
    except (OSError, ConnectionError) as e:
        raise CliError(f"cannot reach the database: {e}") from None


def _describe(result) -> list[str]:
    lines = [
        f"{result.net.role.value} ({result.net.arch.value}): {result.status} after {result.epochs_done} epochs, "
        f"{result.step}/{result.total_steps} steps, {result.seconds:.0f} s; {result.n_train} train / "
        f"{result.n_val} validation images",
    ]
    if result.resumed_from_step is not None:
        lines.append(f"resumed from step {result.resumed_from_step}")
    if result.metrics:
        shown = {k: v for k, v in result.metrics.items() if v is not None}
        lines.append(f"best epoch {result.best_epoch}: " + ", ".join(f"{k} {v}" for k, v in shown.items()))
    if result.model_path:
        lines.append(f"model {result.model_path} sha256 {result.sha256}")
    return lines


def _train(args: argparse.Namespace) -> int:
    from server.vision.learned.config import Arch, NetConfig, Role, TrainConfig
    from server.vision.learned.data import DatasetError, trainable

    role = Role(args.role)
    try:
        net = NetConfig.default(role, Arch(args.arch) if args.arch else None)
        cfg = TrainConfig(
            epochs=args.epochs,
            batch_size=args.batch_size,
            seed=args.seed,
            max_minutes=args.max_minutes,
            threads=args.threads,
            val_fraction=args.val_fraction,
        )
    except ValueError as e:
        raise CliError(str(e)) from None
    out = args.out or Path("runs") / "train" / f"{role.value}-{net.arch.value}-seed{args.seed}"
    try:
        samples = trainable(_samples(args), role)  # bad data is named before torch is imported (seconds)
    except DatasetError as e:
        raise CliError(str(e)) from None
    from tqdm import tqdm

    from server.vision.learned.model_file import ModelFileError
    from server.vision.learned.training import Trainer

    try:
        trainer = Trainer(net, cfg, samples, out, meta={"source": _source(args)})
    except DatasetError as e:
        raise CliError(str(e)) from None
    bar = tqdm(total=trainer.steps_per_epoch * cfg.epochs, desc=f"train {role.value}", unit="step", file=sys.stderr)

    def progress(p) -> None:
        bar.n = p.step
        post = {"epoch": f"{p.epoch}/{p.epochs}"}
        if p.loss is not None:
            post["loss"] = f"{p.loss:.3f}"
        bar.set_postfix(post, refresh=True)

    try:
        result = trainer.run(on_progress=progress)
    except (DatasetError, ModelFileError) as e:
        raise CliError(str(e)) from None
    finally:
        bar.close()
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        for line in _describe(result):
            print(line)
    return 0


def _source(args: argparse.Namespace) -> dict:
    return {"data": str(args.data)} if args.data is not None else {"label_set": args.label_set}


def register(sub, bench) -> None:
    from server.vision.learned.config import ROLE_ARCHS

    p = sub.add_parser("train", help="train a perception network (endpoints, knots or pull points)")
    p.add_argument("role", choices=ROLES)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--label-set", type=int, help="a label set of the service's database")
    src.add_argument("--data", type=Path, help="an exported COCO file (images beside it or under --images)")
    p.add_argument("--images", type=Path, help="folder of the COCO file's images")
    archs = sorted({a.value for v in ROLE_ARCHS.values() for a in v})
    p.add_argument("--arch", choices=archs, help="default: the role's compact CPU network")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--max-minutes", type=float, help="stop (and keep a resumable checkpoint) after this long")
    p.add_argument("--seed", type=int, default=0, help="the split, initialisation and augmentation")
    p.add_argument("--val-fraction", type=float, default=0.2)
    p.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    p.add_argument("--out", type=Path, help="run folder (default runs/train/ROLE-ARCH-seedS); resumes what is there")
    p.add_argument("--json", action="store_true")
    add_db_arguments(p)
    p.set_defaults(func=_train)
