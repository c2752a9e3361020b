"""RAPID data literals as RWS reads and writes them, and the YuMi's joint order.

RWS carries every RAPID value as its literal text (``[[10,20,30,0,45,0],[-120,9E+09,9E+09,9E+09,9E+09,9E+09]]``).
The YuMi's seventh joint (the arm angle, physically the third from the body) is the external axis ``eax_a``, so the
URDF order is ABB axes [1, 2, 7, 3, 4, 5, 6].
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

UNUSED_AXIS = 9e9  # RAPID's value for an external axis that is not there
RapidValue = float | bool | str | list["RapidValue"]

_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


class RapidLiteralError(ValueError):
    """Text that is not a RAPID literal of the expected shape."""


def format_num(x: float) -> str:
    """A RAPID ``num`` (single precision, so 7 significant digits), ``9E+09`` for unused axes."""
    if not math.isfinite(x):
        raise RapidLiteralError(f"RAPID has no literal for {x}")
    if x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return format(x, ".7g").upper()


def format_value(v: RapidValue) -> str:
    """The literal of a Python value: bool → TRUE/FALSE, str → quoted, number → num, sequence → aggregate."""
    if isinstance(v, bool):
        return "TRUE" if v else "FALSE"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '""') + '"'
    if isinstance(v, int | float):
        return format_num(float(v))
    if isinstance(v, list | tuple):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    raise RapidLiteralError(f"no RAPID literal for {type(v).__name__}")


def parse_value(text: str) -> RapidValue:
    """Parse a literal into nested lists of float, bool and str."""
    value, end = _parse(text.strip(), 0)
    if end != len(text.strip()):
        raise RapidLiteralError(f"trailing text after a RAPID literal: {text!r}")
    return value


def _skip(text: str, i: int) -> int:
    while i < len(text) and text[i].isspace():
        i += 1
    return i


def _parse(text: str, i: int) -> tuple[RapidValue, int]:
    i = _skip(text, i)
    if i >= len(text):
        raise RapidLiteralError(f"a RAPID literal ends early: {text!r}")
    c = text[i]
    if c == "[":
        items: list[RapidValue] = []
        i = _skip(text, i + 1)
        if i < len(text) and text[i] == "]":
            return items, i + 1
        while True:
            item, i = _parse(text, i)
            items.append(item)
            i = _skip(text, i)
            if i >= len(text):
                raise RapidLiteralError(f"unclosed [ in {text!r}")
            if text[i] == "]":
                return items, i + 1
            if text[i] != ",":
                raise RapidLiteralError(f"expected , or ] at {i} in {text!r}")
            i += 1
    if c == '"':
        out = []
        i += 1
        while i < len(text):
            if text[i] == '"':
                if i + 1 < len(text) and text[i + 1] == '"':
                    out.append('"')
                    i += 2
                    continue
                return "".join(out), i + 1
            if text[i] == "\\" and i + 1 < len(text):
                out.append(text[i + 1])
                i += 2
                continue
            out.append(text[i])
            i += 1
        raise RapidLiteralError(f"unclosed string in {text!r}")
    for word, val in (("TRUE", True), ("FALSE", False)):
        if text.startswith(word, i):
            return val, i + len(word)
    m = _NUMBER.match(text, i)
    if m is None:
        raise RapidLiteralError(f"not a RAPID literal at {i}: {text!r}")
    return float(m.group(0)), m.end()


def _floats(v: RapidValue, n: int, what: str) -> list[float]:
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, float) for x in v):
        raise RapidLiteralError(f"{what}: expected {n} numbers, got {v!r}")
    return [float(x) for x in v if isinstance(x, float)]


@dataclass(frozen=True)
class JointTarget:
    """A RAPID ``jointtarget``: robot axes ``rax_1..6`` and external axes ``eax_a..f``, in degrees."""

    rax_deg: tuple[float, float, float, float, float, float]
    eax_deg: tuple[float, float, float, float, float, float] = (UNUSED_AXIS,) * 6

    @classmethod
    def from_urdf(cls, q_rad: Sequence[float] | np.ndarray) -> JointTarget:
        """From the 7 URDF-order joint angles (radians): joint 7 of the URDF chain's third place goes to ``eax_a``."""
        q = np.degrees(np.asarray(q_rad, dtype=np.float64))
        if q.shape != (7,):
            raise RapidLiteralError(f"a YuMi arm has 7 joints, got {q.shape}")
        j1, j2, j7, j3, j4, j5, j6 = (float(x) for x in q)
        return cls((j1, j2, j3, j4, j5, j6), (j7,) + (UNUSED_AXIS,) * 5)

    def to_urdf(self) -> np.ndarray:
        """The 7 URDF-order joint angles in radians."""
        j1, j2, j3, j4, j5, j6 = self.rax_deg
        if self.eax_deg[0] >= UNUSED_AXIS / 10:
            raise RapidLiteralError("eax_a (YuMi joint 7) is unused: not a YuMi arm target")
        return np.radians([j1, j2, self.eax_deg[0], j3, j4, j5, j6])

    def literal(self) -> str:
        return format_value([list(self.rax_deg), list(self.eax_deg)])

    @classmethod
    def parse(cls, text: str) -> JointTarget:
        v = parse_value(text)
        if not isinstance(v, list) or len(v) != 2:
            raise RapidLiteralError(f"jointtarget: expected [[rax],[eax]], got {text!r}")
        rax = _floats(v[0], 6, "jointtarget robax")
        eax = _floats(v[1], 6, "jointtarget extax")
        return cls((rax[0], rax[1], rax[2], rax[3], rax[4], rax[5]), (eax[0], eax[1], eax[2], eax[3], eax[4], eax[5]))


def speeddata(tcp_mps: float, orientation_rps: float, external_dps: float = 5000.0) -> str:
    """A ``speeddata`` literal: TCP mm/s, orientation deg/s, linear and rotational external axes."""
    if tcp_mps <= 0 or orientation_rps <= 0:
        raise RapidLiteralError("speeds must be positive")
    return format_value([tcp_mps * 1000.0, math.degrees(orientation_rps), external_dps, external_dps])
