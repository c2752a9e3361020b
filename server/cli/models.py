"""``sgtm models list|activate|export|import``: the service's model registry from the command line."""

from __future__ import annotations

import argparse
import asyncio
import json
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from server.cli.arguments import add_db_arguments, service_settings
from server.cli.output import CliError


def _with_registry(args: argparse.Namespace, work: Callable[[Any, Path], Awaitable[Any]]) -> Any:
    """Run ``work(sessionmaker, data_dir)`` against the service's database, brought to the current schema."""
    from server.db.engine import make_engine, make_sessionmaker
    from server.db.migrate import upgrade_async
    from server.jobs.model_registry import RegistryError
    from server.vision.learned.model_file import ModelFileError

    settings = service_settings(args)

    async def go() -> Any:
        await upgrade_async(settings.db_url)
        engine = make_engine(settings.db_url)
        try:
            return await work(make_sessionmaker(engine), settings.data_dir)
        finally:
            await engine.dispose()

    try:
        return asyncio.run(go())
    except (RegistryError, ModelFileError) as e:
        raise CliError(str(e)) from None
    except (OSError, ConnectionError) as e:
        raise CliError(f"cannot reach the database: {e}") from None


def _metric_line(m: dict[str, Any]) -> str:
    keys = ("ap50", "precision", "recall", "class_accuracy", "f1", "success")
    return ", ".join(f"{k} {m[k]}" for k in keys if m.get(k) is not None)


def _list(args: argparse.Namespace) -> int:
    from server.jobs import model_registry

    async def work(sm, data_dir):
        return [model_registry.describe(m) for m in await model_registry.list_models(sm, args.role)]

    rows = _with_registry(args, work)
    if args.json:
        print(json.dumps(rows))
        return 0
    if not rows:
        print("no models registered: train one with sgtm train, or sgtm models import FILE")
    for r in rows:
        star = "*" if r["active"] else " "
        head = f"{star} {r['id']:>4}  {r['role']:<10} {r['arch']:<22} {r['source']:<8} {r['sha256'][:12]}"
        print(f"{head}  {_metric_line(r['metrics'])}")
    return 0


def _activate(args: argparse.Namespace) -> int:
    from server.jobs import model_registry

    async def work(sm, data_dir):
        return model_registry.describe(await model_registry.activate(sm, data_dir, args.id))

    row = _with_registry(args, work)
    print(json.dumps(row) if args.json else f"model {row['id']} is now the active {row['role']} model")
    return 0


def _export(args: argparse.Namespace) -> int:
    from server.jobs import model_registry

    async def work(sm, data_dir):
        return await model_registry.export(sm, data_dir, args.id, args.dest)

    path = _with_registry(args, work)
    print(f"wrote {path} and {path.with_suffix('.json')}")
    return 0


def _import(args: argparse.Namespace) -> int:
    from server.db.models import ModelSource
    from server.jobs import model_registry

    async def work(sm, data_dir):
        entry = await model_registry.register(sm, data_dir, args.file, ModelSource.IMPORTED, name=args.name)
        if args.activate:
            entry = await model_registry.activate(sm, data_dir, entry.id)
        return model_registry.describe(entry)

    row = _with_registry(args, work)
    print(json.dumps(row) if args.json else f"imported {args.file} as {row['role']} model {row['id']}")
    return 0


def _ship(args: argparse.Namespace) -> int:
    from server.vision.learned.model_file import ModelFileError
    from server.vision.learned.shipped import ship

    if not args.file.is_file():
        raise CliError(f"no such model file: {args.file}")
    try:
        entry = ship(args.file, args.data, args.command, args.note, args.folder)
    except ModelFileError as e:
        raise CliError(str(e)) from None
    print(json.dumps(entry) if args.json else f"shipped {entry['file']} ({entry['role']}), card {entry['card']}")
    return 0


def register(sub, bench) -> None:
    p = sub.add_parser("models", help="the model registry").add_subparsers(dest="models_command", required=True)
    ls = p.add_parser("list", help="registered models, newest first (* active)")
    ls.add_argument("--role", choices=("endpoints", "knots", "pullpoints"))
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=_list)
    ac = p.add_parser("activate", help="make a model its role's active one (checked against its sha256)")
    ac.add_argument("id", type=int)
    ac.add_argument("--json", action="store_true")
    ac.set_defaults(func=_activate)
    ex = p.add_parser("export", help="copy a model's file and its card out of the registry")
    ex.add_argument("id", type=int)
    ex.add_argument("dest", type=Path, help="a folder or a file name")
    ex.set_defaults(func=_export)
    im = p.add_parser("import", help="register a model file (from sgtm train or another service)")
    im.add_argument("file", type=Path)
    im.add_argument("--name")
    im.add_argument("--activate", action="store_true")
    im.add_argument("--json", action="store_true")
    im.set_defaults(func=_import)
    for cmd in (ls, ac, ex, im):
        add_db_arguments(cmd)
    sh = p.add_parser("ship", help="make a trained model the package's default for its role, with a model card")
    sh.add_argument("file", type=Path)
    sh.add_argument("--data", required=True, help="what it was trained on, for the card")
    sh.add_argument("--command", required=True, help="the command that trained it, for the card")
    sh.add_argument("--note", action="append", help="a line for the card's notes (repeatable)")
    sh.add_argument("--folder", type=Path, help="default: the package's models/ folder")
    sh.add_argument("--json", action="store_true")
    sh.set_defaults(func=_ship)
