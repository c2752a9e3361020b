"""Parametric cable shapes: flat layouts, knot cores with exits, paths of exact length, hanging columns."""

from __future__ import annotations

import numpy as np

from server.core.scene import Knot, parse_choice
from server.sim.cable import resample_polyline

_CUT_GAP = 0.06  # fraction of the closed knot removed at the cut, so the two exits start apart


def polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def trim_to_length(points: np.ndarray, length_m: float, n: int) -> np.ndarray:
    """``n`` vertices equally spaced along the first ``length_m`` of a polyline."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, min(length_m, s[-1]), n)
    return np.stack([np.interp(t, s, points[:, k]) for k in range(points.shape[1])], axis=1)


def serpentine(
    length_m: float, n: int, center: tuple[float, float], width_m: float, z_m: float, turns: int = 4
) -> np.ndarray:
    """A flat S-shaped layout of exactly ``length_m``, runs along y at most ``width_m`` long."""
    gap = 0.06
    run = min((length_m - turns * np.pi * gap / 2) / (turns + 1), width_m)
    if run <= 0:
        raise ValueError("cable too short for the requested serpentine")
    pts: list[np.ndarray] = []
    x, y, direction = 0.0, -run / 2, 1.0
    for k in range(turns + 1):
        ys = np.linspace(y, y + direction * run, 200)
        pts.append(np.stack([np.full_like(ys, x), ys], 1))
        y = y + direction * run
        if k < turns:
            th = np.linspace(0, np.pi, 60)[1:-1]
            pts.append(np.stack([x + gap / 2 - gap / 2 * np.cos(th), y + direction * gap / 2 * np.sin(th)], 1))
            x += gap
            direction = -direction
    p2 = np.vstack(pts)
    cur = polyline_length(p2)
    if cur < length_m:
        p2 = np.vstack([p2, p2[-1] + np.array([0.0, direction]) * (length_m - cur)])
    p2 = p2 - (p2.min(axis=0) + p2.max(axis=0)) / 2 + np.asarray(center)
    p3 = np.column_stack([p2, np.full(len(p2), z_m)])
    return trim_to_length(resample_polyline(p3, 4 * n), length_m, n)


def closed_knot(kind: str, samples: int = 600) -> np.ndarray:
    """Closed parametric knot (trefoil or figure-eight), unit scale; z in [-1, 1] carries over/under."""
    knot = parse_choice(Knot, kind, "knot kind")
    th = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    if knot is Knot.OVERHAND:
        return np.stack([np.sin(th) + 2 * np.sin(2 * th), np.cos(th) - 2 * np.cos(2 * th), -np.sin(3 * th)], 1)
    r = 2 + np.cos(2 * th)
    return np.stack([r * np.cos(3 * th), r * np.sin(3 * th), np.sin(4 * th)], 1)


def _crossings_2d(xy: np.ndarray, z: np.ndarray) -> list[tuple[int, int, float]]:
    """(segment i, segment j, |z difference|) at every crossing of a 2-D polyline (brute force, small curves)."""
    out = []
    n = len(xy) - 1
    for i in range(n):
        a, b = xy[i], xy[i + 1]
        for j in range(i + 2, n):
            c, d = xy[j], xy[j + 1]
            r, s = b - a, d - c
            den = r[0] * s[1] - r[1] * s[0]
            if den == 0:
                continue
            q = c - a
            t = (q[0] * s[1] - q[1] * s[0]) / den
            u = (q[0] * r[1] - q[1] * r[0]) / den
            if 0 <= t < 1 and 0 <= u < 1:
                out.append((i, j, abs((z[i] + t * (z[i + 1] - z[i])) - (z[j] + u * (z[j + 1] - z[j])))))
    return out


def knot_core(kind: str, diameter_m: float, cable_radius_m: float) -> np.ndarray:
    """An open knot arc lying on the table, about ``diameter_m`` across.

    The closed knot is cut at an extreme point (on the outer face, so the exits cross nothing), rotated to the
    top. Both exits leave toward +y: the arc starts on the +x side of the cut and ends on the -x side. Heights keep
    every crossing 2.6 cable radii apart so the strands start out of contact.
    """
    closed = closed_knot(kind)
    n = len(closed)
    # Cut at an extreme point (on the outer face) as far along the curve as possible from every crossing.
    cross = _crossings_2d(np.vstack([closed[:, :2], closed[:1, :2]]), np.append(closed[:, 2], closed[0, 2]))
    at = np.array([i for i, _, _ in cross] + [j for _, j, _ in cross])
    best, best_gap, best_phi = 0, -1.0, 0.0
    for phi in np.linspace(0, 2 * np.pi, 72, endpoint=False):
        idx = int(np.argmax(closed[:, 0] * np.cos(phi) + closed[:, 1] * np.sin(phi)))
        gap = float(np.min(np.minimum(np.abs(at - idx), n - np.abs(at - idx)))) if len(at) else float(n)
        if gap > best_gap:
            best, best_gap, best_phi = idx, gap, phi
    closed = rotate_z(closed, np.pi / 2 - best_phi)
    rolled = np.roll(closed, -best, axis=0)
    # Orient the curve so it travels toward +x through the cut: the arc then starts on the +x side.
    if rolled[1, 0] < rolled[-1, 0]:
        rolled = np.vstack([rolled[:1], rolled[:0:-1]])
    k = int(_CUT_GAP / 2 * len(rolled))
    arc = rolled[k : len(rolled) - k + 1]
    scale = diameter_m / float(np.ptp(arc[:, :2], axis=0).max())
    xy = arc[:, :2] * scale
    zp = arc[:, 2]
    step = 3
    crossings = _crossings_2d(xy[::step], zp[::step])
    gaps = [g for _, _, g in crossings]
    span = 2.6 * 2 * cable_radius_m / max(min(gaps), 1e-3) if gaps else 0.0
    z = (zp - zp.min()) * span
    # Bring both exits down to the table along the stretches before the first and after the last crossing.
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    first = min(min(i, j) for i, j, _ in crossings) * step if crossings else len(s) // 2
    last = max(max(i, j) for i, j, _ in crossings) * step if crossings else len(s) // 2
    ramp_len = 0.8 * min(s[first], s[-1] - s[min(last + step, len(s) - 1)])
    ramp = np.clip(np.minimum(s, s[-1] - s) / max(ramp_len, 1e-6), 0.0, 1.0)
    core = np.column_stack([xy, cable_radius_m + z * ramp])
    return core - np.array([*((core[0, :2] + core[-1, :2]) / 2), 0.0])


def knot_core_of_length(kind: str, arclength_m: float, cable_radius_m: float) -> np.ndarray:
    """A knot core (see ``knot_core``) scaled so its arclength is ``arclength_m``."""
    unit = polyline_length(knot_core(kind, 1.0, cable_radius_m)[:, :2])
    return knot_core(kind, arclength_m / unit, cable_radius_m)


def curl(diameter_m: float, cable_radius_m: float, samples: int = 300) -> np.ndarray:
    """An unknotted loop with one self-crossing (a prolate cycloid arch), entering along -x and leaving along +x.

    The second pass over the crossing lies 2.6 cable radii higher. Loops like this are what SGTM's dangling is
    meant to shake out (paper §IV-B).
    """
    d = 2.0
    t = np.linspace(-np.pi, np.pi, samples)
    x = t - d * np.sin(t)
    y = -d * np.cos(t)
    t0 = 1.895494  # t0 = d·sin(t0): the crossing
    a = diameter_m / (d * (1 - np.cos(t0)))
    lift = 0.5 - 0.5 * np.cos(np.clip((t + t0 / 2) / (t0 / 2 + 0.35), 0.0, 1.0) * np.pi)
    lift *= 0.5 + 0.5 * np.cos(np.clip((t - t0 - 0.35) / 0.6, 0.0, 1.0) * np.pi)
    z = cable_radius_m + 2.6 * 2 * cable_radius_m * lift
    pts = np.stack([a * x, a * (y - y.min()), z], axis=1)
    return pts - np.array([pts[0, 0], 0.0, 0.0])


def rotate_z(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return points @ r.T


def path_of_length(
    a: np.ndarray,
    b: np.ndarray,
    length_m: float,
    z_m: float,
    rng: np.random.Generator,
    side: np.ndarray | None = None,
    max_amplitude_m: float = 0.1,
    samples: int = 400,
) -> np.ndarray:
    """A flat wavy path from a to b whose length is exactly ``length_m`` (≥ |b − a|).

    With ``side`` (a 2-D direction) the waves bulge only toward that side of the chord, away from obstacles.
    The path takes as many waves as it needs to keep their amplitude under ``max_amplitude_m`` (so slack stays
    compact), plus a random one or two.
    """
    a2, b2 = np.asarray(a[:2], float), np.asarray(b[:2], float)
    chord = b2 - a2
    dist = float(np.linalg.norm(chord))
    if length_m < dist - 1e-9:
        raise ValueError("path shorter than the distance it must span")
    u = chord / dist if dist > 0 else np.array([1.0, 0.0])
    perp = np.array([-u[1], u[0]])
    if side is not None and float(perp @ np.asarray(side)) < 0:
        perp = -perp
    t = np.linspace(0.0, 1.0, samples)
    base = a2[None, :] + t[:, None] * chord[None, :]
    sign = 1.0 if side is not None else float(rng.choice([-1.0, 1.0]))
    extra = int(rng.integers(0, 2))

    def build(amp: float, waves: int) -> np.ndarray:
        # One-sided bumps are raised cosines (no cusp where they meet, so no hairpin in the cable).
        shape = (0.5 - 0.5 * np.cos(2 * np.pi * waves * t)) if side is not None else sign * np.sin(np.pi * waves * t)
        return base + (amp * shape)[:, None] * perp[None, :]

    def solve(waves: int) -> float:
        lo, hi = 0.0, max(length_m, 0.05)
        for _ in range(60):
            mid = (lo + hi) / 2
            if polyline_length(build(mid, waves)) < length_m:
                lo = mid
            else:
                hi = mid
        return (lo + hi) / 2

    waves = 1
    while waves < 40 and solve(waves) > max_amplitude_m:
        waves += 1
    waves += extra
    p2 = build(solve(waves), waves)
    return np.column_stack([p2, np.full(samples, z_m)])


def flat_spiral(
    center: np.ndarray,
    entry: np.ndarray,
    length_m: float,
    z_m: float,
    rng: np.random.Generator,
    spacing_m: float = 0.014,
    min_radius_m: float = 0.03,
    samples: int = 600,
) -> np.ndarray:
    """A flat inward spiral of ``length_m`` that starts at ``entry`` and winds toward ``center``.

    Slack lies coiled without crossings, so a long tail fits a small patch of table; its inner end is where a
    held-up column can rise from.
    """
    c = np.asarray(center[:2], dtype=float)
    e = np.asarray(entry[:2], dtype=float)
    r_out = float(np.linalg.norm(e - c))
    if r_out < min_radius_m:
        raise ValueError("spiral entry too close to its centre")
    theta0 = float(np.arctan2(e[1] - c[1], e[0] - c[0]))
    direction = float(rng.choice([-1.0, 1.0]))
    k = spacing_m / (2 * np.pi)  # radius lost per radian
    # Arclength of r(θ) = r_out - kθ is ≈ r_out θ - kθ²/2; solve for θ_end.
    disc = r_out**2 - 2 * k * length_m  # the inner end's radius, squared
    if disc < min_radius_m**2:
        raise ValueError("spiral cannot hold that much cable")
    theta_end = (r_out - np.sqrt(disc)) / k
    th = np.linspace(0.0, theta_end, samples)
    r = r_out - k * th
    ang = theta0 + direction * th
    pts = np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang), np.full(samples, z_m)], axis=1)
    return pts


def hanging_column(base: np.ndarray, length_m: float, rng: np.random.Generator, samples: int = 200) -> np.ndarray:
    """A cable end held straight up above ``base``, with small random sideways waves: about to be dropped."""
    z = np.linspace(0.0, 1.0, samples)
    waves = []
    for _ in range(2):
        amp = rng.uniform(0.005, 0.02) * min(1.0, length_m / 0.5)  # short columns get gentle waves
        freq = rng.uniform(1.0, 4.0)
        phase = rng.uniform(0, 2 * np.pi)
        waves.append(amp * np.sin(2 * np.pi * freq * z + phase) - amp * np.sin(phase))
    lateral = np.stack(waves, axis=1)

    def build(height: float) -> np.ndarray:
        return np.column_stack([lateral, z * height])

    lo, hi = 0.5 * length_m, length_m
    for _ in range(50):
        mid = (lo + hi) / 2
        if polyline_length(build(mid)) > length_m:
            hi = mid
        else:
            lo = mid
    return build(lo) + np.asarray(base)[None, :]


def concat(*parts: np.ndarray) -> np.ndarray:
    """Join polylines end to start, dropping duplicated joints."""
    out = [parts[0]]
    for p in parts[1:]:
        if np.linalg.norm(p[0] - out[-1][-1]) < 1e-9:
            p = p[1:]
        out.append(p)
    return np.vstack(out)


def min_segment_distance(points: np.ndarray, skip: int = 1) -> float:
    """Smallest distance between the axes of two segments more than ``skip`` segments apart.

    For a rod of capsules of radius r, a value below 2r means the strands interpenetrate.
    """
    p = np.asarray(points, dtype=np.float64)
    a, b = p[:-1], p[1:]
    i, j = np.triu_indices(len(a), k=skip + 1)
    p1, q1, p2, q2 = a[i], b[i], a[j], b[j]
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    aa = np.einsum("ij,ij->i", d1, d1)
    ee = np.einsum("ij,ij->i", d2, d2)
    ff = np.einsum("ij,ij->i", d2, r)
    cc = np.einsum("ij,ij->i", d1, r)
    bb = np.einsum("ij,ij->i", d1, d2)
    den = aa * ee - bb * bb
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-18, np.clip((bb * ff - cc * ee) / den, 0.0, 1.0), 0.0)
        t = (bb * s + ff) / ee
        s = np.where(t < 0, np.clip(-cc / aa, 0.0, 1.0), np.where(t > 1, np.clip((bb - cc) / aa, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
    c1 = p1 + d1 * s[:, None]
    c2 = p2 + d2 * t[:, None]
    return float(np.linalg.norm(c1 - c2, axis=1).min()) if len(i) else float("inf")
