"""The ``sgtm`` command line. Each domain registers its subcommands once: the simulator (``sim``), perception,
SGTM trials and the protocol (``trials``), the service (``service``), the hardware (``hardware``), training
(``train``) and the model registry (``models``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from server.cli import hardware, models, perception, service, sim, train, trials
from server.cli.output import CliError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sgtm", description="SGTM cable untangling: the service, the simulator and their tools."
    )
    sub = p.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="benchmarks").add_subparsers(dest="bench_command", required=True)
    for domain in (service, hardware, sim, perception, trials, train, models):
        domain.register(sub, bench)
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
