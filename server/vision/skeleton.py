"""One-pixel-wide skeleton of the cable mask (Zhang-Suen thinning) and its graph features: ends and junctions."""

from __future__ import annotations

import numba
import numpy as np

# 8-neighbourhood in Zhang-Suen order P2..P9 (clockwise from north), as (dv, du).
_NB = np.array([(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)], dtype=np.int64)


@numba.njit(cache=True, error_model="numpy")
def _thin(img: np.ndarray, nb: np.ndarray) -> None:  # pragma: no cover - compiled
    h, w = img.shape
    vs, us = np.nonzero(img)
    cand = np.empty((len(vs), 2), dtype=np.int64)
    n = 0
    for k in range(len(vs)):
        if 0 < vs[k] < h - 1 and 0 < us[k] < w - 1:
            cand[n, 0], cand[n, 1] = vs[k], us[k]
            n += 1
        else:
            img[vs[k], us[k]] = 0
    p = np.zeros(8, dtype=np.uint8)
    remove = np.empty(n, dtype=np.bool_)
    changed = True
    while changed:
        changed = False
        for step in range(2):
            for k in range(n):
                v, u = cand[k, 0], cand[k, 1]
                remove[k] = False
                if img[v, u] == 0:
                    continue
                for j in range(8):
                    p[j] = img[v + nb[j, 0], u + nb[j, 1]]
                b = 0
                a = 0
                for j in range(8):
                    b += p[j]
                    if p[j] == 0 and p[(j + 1) % 8] == 1:
                        a += 1
                if b < 2 or b > 6 or a != 1:
                    continue
                if step == 0:
                    ok = p[0] * p[2] * p[4] == 0 and p[2] * p[4] * p[6] == 0
                else:
                    ok = p[0] * p[2] * p[6] == 0 and p[0] * p[4] * p[6] == 0
                remove[k] = ok
            for k in range(n):
                if remove[k]:
                    img[cand[k, 0], cand[k, 1]] = 0
                    changed = True


def skeletonize(mask: np.ndarray) -> np.ndarray:
    """Boolean skeleton of a boolean mask."""
    img = np.ascontiguousarray(mask, dtype=np.uint8).copy()
    _thin(img, _NB)
    return img.astype(bool)


def neighbour_count(skel: np.ndarray) -> np.ndarray:
    """Number of 8-neighbours on the skeleton, for every pixel (0 off the skeleton)."""
    s = skel.astype(np.uint8)
    p = np.pad(s, 1)
    h, w = s.shape
    count = sum(p[1 + dv : 1 + dv + h, 1 + du : 1 + du + w] for dv, du in _NB)
    return np.where(skel, count, 0)


def branches(skel: np.ndarray) -> np.ndarray:
    """Number of separate skeleton runs around each skeleton pixel (0 off it): 1 at an end, 2 along the cable,
    3 or more at a junction. Unlike the neighbour count, a staircase step of the thinned line still reads 2."""
    s = skel.astype(np.int16)
    p = np.pad(s, 1)
    h, w = s.shape
    ring = [p[1 + dv : 1 + dv + h, 1 + du : 1 + du + w] for dv, du in _NB]
    runs = sum(((ring[j] == 0) & (ring[(j + 1) % 8] == 1)).astype(np.int16) for j in range(8))
    # A pixel whose whole ring is set has no 0 -> 1 transition but is interior to a blob: count it as a junction.
    full = sum(ring) == 8
    return np.where(skel, np.where(full, 3, runs), 0)


def ends(skel: np.ndarray) -> np.ndarray:
    """(row, col) of the skeleton's free ends."""
    return np.argwhere(branches(skel) == 1)


def junctions(skel: np.ndarray) -> np.ndarray:
    """(row, col) of the skeleton's junction pixels."""
    return np.argwhere(branches(skel) >= 3)


@numba.njit(cache=True)
def _walk(skel: np.ndarray, v: int, u: int, max_len: int, nb: np.ndarray) -> tuple:  # pragma: no cover
    """Follow the skeleton from an end pixel until a junction, another end or ``max_len`` pixels.

    Returns (path rows, path cols, reached junction).
    """
    h, w = skel.shape
    vs = np.empty(max_len + 1, dtype=np.int64)
    us = np.empty(max_len + 1, dtype=np.int64)
    pv, pu = -1, -1
    n = 0
    junction = False
    while n <= max_len:
        vs[n], us[n] = v, u
        n += 1
        nxt_v, nxt_u, deg, best = -1, -1, 0, -1
        for j in range(8):
            a, b = v + nb[j, 0], u + nb[j, 1]
            a2, b2 = v + nb[(j + 1) % 8, 0], u + nb[(j + 1) % 8, 1]
            on = 0 <= a < h and 0 <= b < w and skel[a, b]
            on2 = 0 <= a2 < h and 0 <= b2 < w and skel[a2, b2]
            if not on and on2:
                deg += 1  # separate runs of skeleton around this pixel
            if on and not (a == pv and b == pu):
                seen = False
                for k in range(n):
                    if vs[k] == a and us[k] == b:
                        seen = True
                # Of the unvisited neighbours, step to the one farthest from the previous pixel (onward, not
                # sideways into a corner of the thinned line).
                if not seen:
                    far = (a - pv) ** 2 + (b - pu) ** 2 if pv >= 0 else 0
                    if nxt_v < 0 or far > best:
                        nxt_v, nxt_u, best = a, b, far
        if deg >= 3 and n > 1:
            junction = True
            break
        if nxt_v < 0:
            break
        pv, pu = v, u
        v, u = nxt_v, nxt_u
    return vs[:n], us[:n], junction


def walk(skel: np.ndarray, start: tuple[int, int], max_len: int) -> tuple[np.ndarray, bool]:
    """Skeleton path (K x 2, rows/cols) from an end pixel, and whether it ended at a junction."""
    vs, us, junction = _walk(skel, int(start[0]), int(start[1]), int(max_len), _NB)
    return np.stack([vs, us], axis=1), bool(junction)


def prune_spurs(skel: np.ndarray, max_len: int, rounds: int = 2) -> np.ndarray:
    """Remove side branches shorter than ``max_len`` that end in a junction (thinning artefacts at blobs)."""
    s = skel.copy()
    for _ in range(rounds):
        removed = False
        for v, u in ends(s):
            path, junction = walk(s, (v, u), max_len)
            if junction and len(path) < max_len:
                s[path[:-1, 0], path[:-1, 1]] = False  # keep the junction pixel
                removed = True
        if not removed:
            break
    return s
