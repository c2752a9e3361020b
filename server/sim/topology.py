"""Knot topology ground truth for an open cable: knot type, Alexander invariants and minimal knot intervals.

Method (design/simulation.md §7): close the open polyline with two long parallel rays, project along a direction
not parallel to the rays, record crossings as a Gauss code, simplify by Reidemeister I/II moves, and evaluate the
Alexander matrix at t = -1 (the knot determinant) and t = e^{2πi/3}. The open-curve knot type is the majority over
several closure directions, so no answer hinges on one projection. ``knot_intervals`` finds the paper's minimal
knotted sub-arcs K(c) (paper §III-B) by bisection.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations_with_replacement, pairwise

import numba
import numpy as np

OMEGA = complex(math.cos(2 * math.pi / 3), math.sin(2 * math.pi / 3))


@dataclass(frozen=True)
class TopologyConfig:
    """Closure and search settings of the topology ground truth."""

    n_closures: int = 5  # majority vote over this many closures (the same vote everywhere, for consistency)
    ray_scale: float = 100.0  # closing rays are this many times the curve's extent
    min_interval_vertices: int = 3


@dataclass(frozen=True)
class Invariants:
    """Alexander invariants of one closed diagram."""

    determinant: int  # |Δ(-1)|
    omega_sq: int  # |Δ(e^{2πi/3})|², an integer
    n_crossings: int  # after Reidemeister I/II simplification

    @property
    def alexander_omega(self) -> float:
        return math.sqrt(self.omega_sq)


@dataclass(frozen=True)
class Topology:
    """The knot structure of a cable: type, invariants and the paper's minimal knot intervals K(c)."""

    knot_type: str
    determinant: int
    alexander_omega: float
    intervals: tuple[tuple[float, float, str], ...]

    @property
    def n_knots(self) -> int:
        return len(self.intervals)

    @property
    def untangled(self) -> bool:
        return self.knot_type == "0_1"

    def to_dict(self) -> dict:
        return {
            "knot_type": self.knot_type,
            "determinant": self.determinant,
            "alexander_omega": round(self.alexander_omega, 6),
            "n_knots": self.n_knots,
            "intervals": [[round(a, 6), round(b, 6), t] for a, b, t in self.intervals],
            "untangled": self.untangled,
        }


# Prime knots up to 7 crossings whose (|Δ(-1)|, |Δ(ω)|²) pairs are distinct from each other and from the composites
# of 3_1 and 4_1 that SGTM meets. |Δ(ω)|² = a² - ab + b² for Δ(ω) = a + bω.
_PRIME = {
    "3_1": (3, 4),
    "4_1": (5, 16),
    "5_1": (5, 1),
    "5_2": (7, 25),
    "6_1": (9, 49),
    "6_2": (11, 25),
    "6_3": (13, 49),
    "7_1": (7, 1),
}


@lru_cache(maxsize=1)
def _knot_table() -> dict[tuple[int, int], str]:
    table: dict[tuple[int, int], str] = {(1, 1): "0_1"}
    names = sorted(_PRIME)
    for k in (1, 2, 3):
        for combo in combinations_with_replacement(names, k):
            det, w = 1, 1
            for c in combo:
                det *= _PRIME[c][0]
                w *= _PRIME[c][1]
            table.setdefault((det, w), "#".join(sorted(combo)))
    return table


def knot_name(det: int, omega_sq: int) -> str:
    """Rolfsen name for an invariant pair; unknown pairs are named by their invariants."""
    name = _knot_table().get((det, omega_sq))
    return name if name is not None else f"K(det={det},w2={omega_sq})"


# ---------------------------------------------------------------------------------------------- crossings
@numba.njit(cache=True)
def _crossings(xy: np.ndarray, h: np.ndarray, closed: bool):  # pragma: no cover - compiled
    """Crossings of a polygon's projection: (position_a, position_b, a_over, sign) for each pair."""
    n = xy.shape[0]
    nseg = n if closed else n - 1
    cap = 256
    pa = np.empty(cap)
    pb = np.empty(cap)
    over = np.empty(cap, dtype=np.bool_)
    sign = np.empty(cap, dtype=np.int8)
    lo = np.empty((nseg, 2))
    hi = np.empty((nseg, 2))
    for i in range(nseg):
        j = (i + 1) % n
        for k in range(2):
            lo[i, k] = min(xy[i, k], xy[j, k])
            hi[i, k] = max(xy[i, k], xy[j, k])
    m = 0
    for i in range(nseg):
        i1 = (i + 1) % n
        for j in range(i + 2, nseg):
            if closed and i == 0 and j == nseg - 1:
                continue
            if lo[i, 0] > hi[j, 0] or lo[j, 0] > hi[i, 0] or lo[i, 1] > hi[j, 1] or lo[j, 1] > hi[i, 1]:
                continue
            j1 = (j + 1) % n
            dx1 = xy[i1, 0] - xy[i, 0]
            dy1 = xy[i1, 1] - xy[i, 1]
            dx2 = xy[j1, 0] - xy[j, 0]
            dy2 = xy[j1, 1] - xy[j, 1]
            den = dx1 * dy2 - dy1 * dx2
            if den == 0.0:
                continue
            rx = xy[j, 0] - xy[i, 0]
            ry = xy[j, 1] - xy[i, 1]
            s = (rx * dy2 - ry * dx2) / den
            t = (rx * dy1 - ry * dx1) / den
            if s < 0.0 or s >= 1.0 or t < 0.0 or t >= 1.0:
                continue
            if m == cap:
                cap *= 2
                pa2 = np.empty(cap)
                pb2 = np.empty(cap)
                ov2 = np.empty(cap, dtype=np.bool_)
                sg2 = np.empty(cap, dtype=np.int8)
                pa2[:m] = pa[:m]
                pb2[:m] = pb[:m]
                ov2[:m] = over[:m]
                sg2[:m] = sign[:m]
                pa, pb, over, sign = pa2, pb2, ov2, sg2
            ha = h[i] + s * (h[i1] - h[i])
            hb = h[j] + t * (h[j1] - h[j])
            a_over = ha > hb
            # Right-handed crossing: (over direction x under direction) points toward the viewer.
            c = den if a_over else -den
            pa[m] = i + s
            pb[m] = j + t
            over[m] = a_over
            sign[m] = 1 if c > 0 else -1
            m += 1
    return pa[:m], pb[:m], over[:m], sign[:m]


def _frame(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to w, forming a right-handed frame (e1, e2, w)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, w)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(w, e1)
    return e1, e2


def gauss_code(closed: np.ndarray, w: np.ndarray) -> list[tuple[int, bool, int]]:
    """Crossing events of a closed polygon viewed from +w, ordered along the curve: (id, is_over, sign)."""
    e1, e2 = _frame(w)
    xy = np.ascontiguousarray(np.stack([closed @ e1, closed @ e2], axis=1))
    h = np.ascontiguousarray(closed @ w)
    pa, pb, over, sign = _crossings(xy, h, True)
    events = []
    for k in range(len(pa)):
        events.append((pa[k], k, bool(over[k]), int(sign[k])))
        events.append((pb[k], k, not bool(over[k]), int(sign[k])))
    events.sort()
    return [(k, o, s) for _, k, o, s in events]


def simplify(code: list[tuple[int, bool, int]]) -> list[tuple[int, bool, int]]:
    """Remove Reidemeister I loops and II bigons until none is left (valid on the sphere, see module doc)."""
    code = list(code)
    changed = True
    while changed and code:
        changed = False
        n = len(code)
        where: dict[int, list[int]] = {}
        for idx, (k, _, _) in enumerate(code):
            where.setdefault(k, []).append(idx)
        drop: set[int] = set()
        for idx in range(n):
            a, b = code[idx], code[(idx + 1) % n]
            if idx in drop or (idx + 1) % n in drop:
                continue
            if a[0] == b[0]:  # R1: a crossing met twice in a row
                drop.update((idx, (idx + 1) % n))
                changed = True
                break
            if a[1] == b[1]:  # both over (or both under): look for the matching pair on the other strand
                ia = next(p for p in where[a[0]] if p != idx)
                ib = next(p for p in where[b[0]] if p != (idx + 1) % n)
                if (ia - ib) % n in (1, n - 1):
                    drop.update((idx, (idx + 1) % n, ia, ib))
                    changed = True
                    break
        if drop:
            code = [c for i, c in enumerate(code) if i not in drop]
    return code


def invariants(code: list[tuple[int, bool, int]]) -> Invariants:
    """|Δ(-1)| and |Δ(ω)|² from the Alexander matrix of a Gauss code (Wirtinger presentation, Fox calculus)."""
    code = simplify(code)
    ids = sorted({k for k, _, _ in code})
    n = len(ids)
    if n == 0:
        return Invariants(1, 1, 0)
    relabel = {k: i for i, k in enumerate(ids)}
    # Arcs run between consecutive under-passes; arc j starts after the j-th under event.
    under_pos = [i for i, (_, o, _) in enumerate(code) if not o]
    m = len(code)
    arc_of = np.empty(m, dtype=np.int64)
    first = under_pos[0]
    arc = -1
    for step in range(m):
        i = (first + step) % m
        if not code[i][1]:
            arc += 1
        arc_of[i] = arc % n
    rows: dict[int, tuple[int, int, int, int]] = {}
    over_arc: dict[int, int] = {}
    for i, (k, o, _) in enumerate(code):
        if o:
            over_arc[relabel[k]] = int(arc_of[i])
    for i, (k, o, s) in enumerate(code):
        if not o:
            c = relabel[k]
            incoming = int(arc_of[(i - 1) % m])
            outgoing = int(arc_of[i])
            rows[c] = (over_arc[c], incoming, outgoing, s)

    def det_at(t: complex) -> complex:
        a = np.zeros((n, n), dtype=complex)
        for c, (ko, ki, kj, s) in rows.items():
            if s > 0:
                a[c, ko] += 1 - t
                a[c, ki] += t
                a[c, kj] += -1
            else:
                a[c, ko] += 1 - t
                a[c, ki] += -1
                a[c, kj] += t
        if n == 1:
            return complex(1.0)
        return complex(np.linalg.det(a[1:, 1:]))

    det = round(abs(det_at(-1.0)))
    omega_sq = round(abs(det_at(OMEGA)) ** 2)
    return Invariants(det, omega_sq, n)


# --------------------------------------------------------------------------------------- open curves
_VIEW = np.array([0.1234, 0.2345, 0.9642]) / np.linalg.norm([0.1234, 0.2345, 0.9642])


@lru_cache(maxsize=8)
def closure_jitters(k: int) -> np.ndarray:
    """k fixed, well-spread unit vectors (Fibonacci sphere); the first is zero. Deterministic answers."""
    i = np.arange(k)
    z = 1.0 - 2.0 * (i + 0.5) / k
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    out = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    out[0] = 0.0
    return out


def close_pulled_apart(points: np.ndarray, jitter: np.ndarray, scale: float) -> np.ndarray:
    """Close an open curve as if its ends were pulled apart: rays from each end away from the centroid.

    The rays run ``scale`` times the curve's extent out, and are joined along a far sphere, so every crossing of
    the closing arc with the curve is a real crossing of a closed polygon (all of them are counted).
    """
    c = points.mean(axis=0)
    extent = float(np.ptp(points, axis=0).max()) or 1.0
    dirs = []
    for end in (points[0], points[-1]):
        d = end - c
        nd = float(np.linalg.norm(d))
        d = d / nd if nd > 1e-9 * extent else np.array([0.0, 0.0, 1.0])
        d = d + 0.35 * jitter
        dirs.append(d / np.linalg.norm(d))
    d0, d1 = dirs
    far = scale * extent
    if float(d0 @ d1) < -0.999:  # antipodal: go round through a perpendicular direction
        mid = np.cross(d0, [0.0, 0.0, 1.0] if abs(d0[2]) < 0.9 else [1.0, 0.0, 0.0])
        way = [d1, mid / np.linalg.norm(mid), d0]
    else:
        way = [d1, d0]
    arc = []
    for u, v in pairwise(way):
        for t in np.linspace(0.0, 1.0, 9)[:-1]:
            w = (1 - t) * u + t * v
            arc.append(c + far * w / np.linalg.norm(w))
    arc.append(c + far * d0)
    return np.vstack([points, np.array(arc)])


def closure_invariants(
    points: np.ndarray, jitter: np.ndarray, scale: float = 100.0, view: np.ndarray = _VIEW
) -> Invariants:
    """Invariants of the open curve closed by pulling its ends apart, viewed from ``view``."""
    return invariants(gauss_code(close_pulled_apart(points, jitter, scale), view))


def crossing_count(points: np.ndarray, view: np.ndarray) -> int:
    """Number of self-crossings of an open polyline seen from direction ``view`` (no closure)."""
    w = np.asarray(view, dtype=np.float64)
    w = w / np.linalg.norm(w)
    e1, e2 = _frame(w)
    p = np.asarray(points, dtype=np.float64)
    xy = np.ascontiguousarray(np.stack([p @ e1, p @ e2], axis=1))
    pa, _, _, _ = _crossings(xy, np.ascontiguousarray(p @ w), False)
    return len(pa)


def planar_crossings(xy: np.ndarray, height: np.ndarray) -> list[tuple[float, float, bool]]:
    """Crossings of an open polyline drawn in a plane: (position a, position b, a is over) per crossing.

    Positions are fractional vertex indices with a < b; ``height`` says which strand is nearer the viewer.
    """
    pa, pb, over, _ = _crossings(
        np.ascontiguousarray(xy, dtype=np.float64), np.ascontiguousarray(height, dtype=np.float64), False
    )
    return [(float(a), float(b), bool(o)) for a, b, o in zip(pa, pb, over, strict=True)]


def validate_curve(points: np.ndarray) -> np.ndarray:
    """Check an input polyline and return it as float64 (N, 3); raises ValueError naming the problem."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"expected an N x 3 array of points, got shape {p.shape}")
    if p.shape[0] < 4:
        raise ValueError(f"need at least 4 points, got {p.shape[0]}")
    if not np.isfinite(p).all():
        raise ValueError("points contain NaN or infinite values")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0])
    p = p[keep]
    if p.shape[0] < 4:
        raise ValueError("fewer than 4 distinct points")
    return p


def vote(points: np.ndarray, cfg: TopologyConfig = TopologyConfig()) -> tuple[str, Invariants]:
    """Majority knot type over several closures, with the invariants of a winning closure."""
    results = [closure_invariants(points, j, cfg.ray_scale) for j in closure_jitters(cfg.n_closures)]
    names = [knot_name(r.determinant, r.omega_sq) for r in results]
    winner, _ = Counter(names).most_common(1)[0]
    return winner, results[names.index(winner)]


def knot_type(points: np.ndarray, cfg: TopologyConfig = TopologyConfig()) -> str:
    return vote(validate_curve(points), cfg)[0]


def _type(p: np.ndarray, a: int, b: int, cfg: TopologyConfig) -> str:
    return vote(p[a : b + 1], cfg)[0]


def _factors(name: str) -> list[str]:
    return [] if name == "0_1" else name.split("#")


def _without(name: str, factor: str) -> str:
    parts = _factors(name)
    if factor in parts:
        parts.remove(factor)
    return "#".join(sorted(parts)) if parts else "0_1"


def _all_known(name: str) -> bool:
    return all(f in _PRIME for f in _factors(name))


def _completes(
    p: np.ndarray, start: int, b: int, remaining: str, cfg: TopologyConfig, strict: bool = True
) -> str | None:
    """The knot that p[start..b] completes, if it is a prime factor of ``remaining`` and the rest of the cable
    holds exactly the other factors (or, not ``strict``, any knot at all); None otherwise."""
    t = _type(p, start, b, cfg)
    if t == "0_1":
        return None
    if not strict or not _all_known(remaining):
        return t
    if t in _factors(remaining) and (b == len(p) - 1 or _type(p, b, len(p) - 1, cfg) == _without(remaining, t)):
        return t
    return None


def _next_interval_end(
    p: np.ndarray, start: int, remaining: str, cfg: TopologyConfig, strict: bool = True
) -> tuple[int, str] | None:
    """Smallest b completing a knot from ``start``: a coarse scan, then the exact index inside the stride."""
    n = len(p)
    mn = cfg.min_interval_vertices
    stride = max(1, n // 50)
    prev = start + mn - 1
    for b in [*range(start + mn, n - 1, stride), n - 1]:
        t = _completes(p, start, b, remaining, cfg, strict)
        if t is not None:
            for bb in range(prev + 1, b):
                tt = _completes(p, start, bb, remaining, cfg, strict)
                if tt is not None:
                    return bb, tt
            return b, t
        prev = b
    return None


def _last_start(p: np.ndarray, b: int, lo: int, t: str, cfg: TopologyConfig) -> int:
    """Largest a ≥ lo with p[a..b] of type t (lo when none is)."""
    for a in range(b - cfg.min_interval_vertices, lo - 1, -1):
        if _type(p, a, b, cfg) == t:
            return a
    return lo


def knot_intervals(points: np.ndarray, cfg: TopologyConfig = TopologyConfig()) -> list[tuple[int, int, str]]:
    """The paper's minimal knot intervals K(c) as vertex index triples (a, b, type), in order along the cable.

    For the arc still to explain (type R), the next interval ends at the smallest b where [start, b] is a prime
    factor P of R and [b, end] is R without P; it starts at the largest a where [a, b] is still P. Requiring the
    remainder to match keeps a partial figure-eight (which can close as a trefoil) from ending an interval early.
    Scans rather than bisects: knottedness of a sub-arc is not exactly monotone near a knot's boundary.
    """
    p = points
    n = len(p)
    mn = cfg.min_interval_vertices
    out: list[tuple[int, int, str]] = []
    start = 0
    remaining = _type(p, 0, n - 1, cfg)
    while remaining != "0_1" and start < n - mn:
        found = _next_interval_end(p, start, remaining, cfg)
        strict = found is not None
        if not strict:
            # Knots that are not separable along the cable (a tail threaded through another knot): take the first
            # knotted sub-arc, whatever its type, so a knotted cable always has an interval.
            found = _next_interval_end(p, start, remaining, cfg, strict=False)
        if found is None:
            break
        b, t = found
        # The first b to complete the knot is marginal (it depends on the long tail's closure): widen it, find the
        # largest start, then the smallest end from that start, then the largest start again.
        a = _last_start(p, min(n - 1, b + max(mn, n // 10)), start, t, cfg)
        b = next((e for e in range(a + mn, n) if _type(p, a, e, cfg) == t), b)
        a = _last_start(p, b, a, t, cfg)
        out.append((a, b, t))
        remaining = _without(remaining, t) if strict and _all_known(remaining) else _type(p, b, n - 1, cfg)
        start = b
    return out


def analyze(points: np.ndarray, cfg: TopologyConfig = TopologyConfig()) -> Topology:
    """Full topology of an open polyline (any units, any vertex count)."""
    p = validate_curve(points)
    name, inv = vote(p, cfg)
    intervals: list[tuple[float, float, str]] = []
    if name != "0_1":
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        s /= s[-1]
        intervals = [(float(s[a]), float(s[b]), t) for a, b, t in knot_intervals(p, cfg)]
    return Topology(name, inv.determinant, inv.alexander_omega, tuple(intervals))
