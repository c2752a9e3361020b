"""Arguments more than one command takes: the scene a (tier, seed) stands for, with its overrides; where the
service's database and data directory are."""

from __future__ import annotations

import argparse
from pathlib import Path

from server.cli.output import CliError
from server.core import TIERS, Knot, Position, Separation, Tightness


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """--tier, --seed and the scene overrides, with the core vocabulary as their choices."""
    p.add_argument("--tier", type=int, required=True, choices=TIERS)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--knot", choices=[str(k) for k in Knot])
    p.add_argument("--tightness", choices=[str(t) for t in Tightness])
    p.add_argument("--position", choices=[str(p) for p in Position], help="tier 1: where the knot lies")
    p.add_argument("--separation", choices=[str(s) for s in Separation], help="tier 2: cable between the knots")


def add_db_arguments(p: argparse.ArgumentParser) -> None:
    """The flags that find the service's database and data directory."""
    p.add_argument("--data-dir", type=Path, help="SQLite database, trial records and checkpoints (default ./data)")
    p.add_argument(
        "--database-url", help="postgresql://user@host/db for PostgreSQL (default: SQLite in the data directory)"
    )


FLAGS = {"worker_name": "--name", "job_kinds": "--kinds"}  # settings whose flag is not their own name


def _flag(loc: tuple, given: dict) -> str:
    """Where a bad setting came from: its flag, or its ``SGTM_*`` variable when no flag gave it."""
    key = "_".join(map(str, loc[:1]))
    if not key:
        return "settings"
    if key not in given:
        return "SGTM_" + key.upper()
    return FLAGS.get(key) or "--" + "-".join(map(str, loc)).replace("_", "-")


def service_settings(args: argparse.Namespace):
    """The service's settings from the flags of ``add_db_arguments`` (and ``sgtm serve``'s), checked: a bad value
    is a CliError naming its flag."""
    from pydantic import ValidationError

    from server.config import Settings
    from server.db.engine import normalise_url

    over = {
        k: v
        for k, v in {
            "host": getattr(args, "host", None),
            "port": getattr(args, "port", None),
            "data_dir": args.data_dir,
            "database_url": args.database_url,
            "backend": getattr(args, "backend", None),
            "workers": getattr(args, "workers", None),
            "robot_config": getattr(args, "robot_config", None),
            "run_jobs": False if getattr(args, "no_runner", False) else None,
            "job_kinds": getattr(args, "kinds", None),
            "worker_name": getattr(args, "name", None),
            "ray_address": getattr(args, "ray_address", None),
        }.items()
        if v is not None
    }
    try:
        settings = Settings(**over)
    except ValidationError as e:
        raise CliError("; ".join(f"{_flag(err['loc'], over)}: {err['msg']}" for err in e.errors())) from None
    try:
        normalise_url(settings.db_url)
    except Exception as e:
        raise CliError(f"--database-url: {e}") from None
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"--data-dir {settings.data_dir}: {e.strerror}") from None
    return settings


def add_model_argument(p: argparse.ArgumentParser) -> None:
    """--model ROLE=FILE, repeatable: the learned backend's model files."""
    p.add_argument(
        "--model",
        action="append",
        metavar="ROLE=FILE",
        help="learned perception: a model file for endpoints, knots or pullpoints (default: the shipped models)",
    )


def model_refs(given: list[str] | None) -> dict[str, dict] | None:
    """``--model ROLE=FILE`` flags as the learned backend's models (the shipped ones fill the other roles)."""
    if not given:
        return None
    from server.vision.learned.config import Role
    from server.vision.learned.shipped import shipped

    refs = {r.value: ref.to_dict() for r, ref in shipped().items()}
    roles = [r.value for r in Role]
    for g in given:
        role, sep, path = g.partition("=")
        if not sep or role not in roles or not path:
            raise CliError(f"--model {g!r}: expected ROLE=FILE with ROLE one of {', '.join(roles)}")
        if not Path(path).is_file():
            raise CliError(f"--model {g!r}: no such file {path}")
        refs[role] = {"role": role, "path": path, "sha256": None, "label": f"file:{path}"}
    return refs
