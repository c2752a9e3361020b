"""The JSON-lines log of a protocol run: one finished trial a line (its spec and result, the action mix
included), appended as each trial ends, so an interrupted run resumes where it stopped."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

from server.core import TrialSpec


class TrialLogError(ValueError):
    """A log line that is not a finished trial: names the file and line."""


def spec_key(spec: dict | TrialSpec) -> str:
    """Identity of a trial in a log: its whole spec (scene, seed, policy, perception, backend, cap)."""
    d = spec.to_dict() if isinstance(spec, TrialSpec) else spec
    return json.dumps({k: d.get(k) for k in sorted(TrialSpec.__dataclass_fields__)}, sort_keys=True)


def read(path: Path) -> list[dict]:
    """Every finished trial in a log, in order; a missing file is an empty log. A torn last line (the run was
    killed while writing it) is ignored; any other bad line raises ``TrialLogError``."""
    if not path.exists():
        return []
    rows: list[dict] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            TrialSpec(**row["spec"])
            if not isinstance(row["result"], dict):
                raise TypeError("result is not an object")
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            if n == len(lines) and not line.endswith("}"):
                break
            raise TrialLogError(f"{path}: line {n} is not a finished trial ({type(e).__name__}: {e})") from e
        rows.append(row)
    return rows


def drop_torn_tail(path: Path) -> bool:
    """Cut a last line the run did not finish writing (killed mid-write), so new lines start cleanly. Returns
    whether one was cut."""
    if not path.exists():
        return False
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return False
    cut = data.rfind(b"\n") + 1
    try:
        json.loads(data[cut:])
        path.write_bytes(data + b"\n")  # a whole line, only missing its newline
        return False
    except ValueError:
        path.write_bytes(data[:cut])
        return True


def append(path: Path, row: dict) -> None:
    """Add one finished trial as one line, flushed to disk before returning."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(row) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def pending(specs: Iterable[TrialSpec], done: list[dict]) -> list[TrialSpec]:
    """The specs not yet in the log (each counted once: a spec listed twice runs twice unless logged twice)."""
    have: dict[str, int] = {}
    for row in done:
        k = spec_key(row["spec"])
        have[k] = have.get(k, 0) + 1
    out = []
    for s in specs:
        k = spec_key(s)
        if have.get(k, 0) > 0:
            have[k] -= 1
        else:
            out.append(s)
    return out
