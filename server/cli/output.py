"""What every command prints the same way: a one-line error for bad input, benchmark figures, progress."""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable, Iterable, Iterator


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


@contextlib.contextmanager
def step_bar(enabled: bool, desc: str, total: int | None = None, unit: str = "step") -> Iterator[Callable[[str], None]]:
    """A progress bar on stderr that each call of the yielded ``step(note)`` advances, showing the note; silent when
    not ``enabled`` (under ``--json``). A benchmark's ``ValueError`` leaves as a one-line ``CliError``."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr) if enabled else None

    def step(note: str) -> None:
        if bar is not None:
            bar.set_postfix_str(note)
            bar.update(1)

    try:
        yield step
    except ValueError as e:
        raise CliError(str(e)) from e
    finally:
        if bar is not None:
            bar.close()
