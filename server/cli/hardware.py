"""``sgtm doctor``: the lab's hardware checked, one line per check, each with its fix."""

from __future__ import annotations

import argparse
import asyncio
import json
from pathlib import Path

from server.cli.output import CliError


def _doctor(args: argparse.Namespace) -> int:
    from server.robot.doctor import run_checks
    from server.robot.lab_config import LabConfig, LabConfigError

    try:
        cfg = LabConfig.load(args.robot_config)
    except LabConfigError as e:
        raise CliError(str(e)) from e
    checks = asyncio.run(run_checks(cfg))
    if args.json:
        print(json.dumps({"ok": all(c.ok for c in checks), "checks": [c.to_dict() for c in checks]}))
    else:
        for c in checks:
            print(c.line())
    return 0 if all(c.ok for c in checks) else 1


def _bench_hardware(args: argparse.Namespace) -> int:
    from server.bench.hardware import describe, run
    from server.cli.output import step_bar

    if args.repeats < 1:
        raise CliError("--repeats must be at least 1")
    with step_bar(not args.json, "bench hardware", total=5 * args.repeats, unit="cmd") as step:
        out = run(args.repeats, step)
    print(json.dumps(out) if args.json else "\n".join(describe(out)))
    return 0


def register(sub, bench) -> None:
    d = sub.add_parser("doctor", help="check the attached YuMi and PhoXi against a lab config")
    d.add_argument("--robot-config", type=Path, required=True, help="the lab config (TOML)")
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=_doctor)

    bh = bench.add_parser("hardware", help="the YuMi and PhoXi drivers' overhead per command, over the fakes")
    bh.add_argument("--repeats", type=int, default=20)
    bh.add_argument("--json", action="store_true")
    bh.set_defaults(func=_bench_hardware)
