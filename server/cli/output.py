"""What every command prints the same way: a one-line error for bad input, benchmark figures, progress."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterable


class CliError(Exception):
    """A problem with the user's input, reported as one line without a traceback."""


def print_figures(figures: dict, describe: Callable[[dict], Iterable[str]], as_json: bool) -> int:
    """A benchmark's figures: one JSON object, or its human-readable lines."""
    if as_json:
        print(json.dumps(figures))
    else:
        for line in describe(figures):
            print(line)
    return 0


def stderr_progress(attempt: int, total: int, note: str) -> None:
    """Start-state generation's progress, on stderr so ``--json`` output stays one object."""
    print(f"  attempt {attempt}/{total}: {note}", file=sys.stderr, flush=True)
