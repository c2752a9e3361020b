"""The paper's visual cable tracing (§IV-C): BFS along the cable mask from an endpoint to the first crossing.

Each BFS layer is a frontier; once the frontier's bounding box has a side over 12 px the search is bleeding
across another cable segment, i.e. it reached a crossing. It then backs off 100 px along the traced path and
returns that pixel as the grasp for physical tracing, with the slide direction along the cable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.vision.percept import TraceEnd, TraceResult

_NB8 = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class VisualTracingConfig:
    frontier_box_px: int = 12  # paper: stop when the frontier's bounding box side exceeds 12 px
    backoff_px: float = 100.0  # paper: back-track 100 px from the crossing
    # Ours: skip the bleed test until the search has left the start (a plug is ~12 px across, so the first
    # frontiers around it are as wide as a crossing); the paper does not say how it starts.
    warmup_px: int = 16
    snap_radius_px: int = 12  # an endpoint pixel off the mask is moved to the nearest mask pixel within this
    direction_px: float = 10.0  # the slide direction is taken over this much path ahead of the grasp


def _snap(mask: np.ndarray, px: tuple[float, float], radius: int) -> tuple[int, int] | None:
    h, w = mask.shape
    u, v = round(px[0]), round(px[1])
    v0, v1, u0, u1 = max(0, v - radius), min(h, v + radius + 1), max(0, u - radius), min(w, u + radius + 1)
    ys, xs = np.nonzero(mask[v0:v1, u0:u1])
    if len(ys) == 0:
        return None
    d = (ys + v0 - v) ** 2 + (xs + u0 - u) ** 2
    k = int(np.argmin(d))
    return int(ys[k] + v0), int(xs[k] + u0)


def _path_to(parent: dict[tuple[int, int], tuple[int, int] | None], end: tuple[int, int]) -> np.ndarray:
    path = [end]
    p = parent[end]
    while p is not None:
        path.append(p)
        p = parent[p]
    path.reverse()
    return np.array([(u, v) for v, u in path], dtype=np.float64)  # (u, v)


def _at_arclength(path: np.ndarray, s: np.ndarray, target: float) -> np.ndarray:
    k = int(np.clip(np.searchsorted(s, target), 0, len(path) - 1))
    return path[k]


def trace(
    mask: np.ndarray, endpoint_px: tuple[float, float], cfg: VisualTracingConfig = VisualTracingConfig()
) -> TraceResult:
    """Trace the cable mask from ``endpoint_px`` (u, v); raises ValueError if no cable is near the endpoint."""
    start = _snap(mask, endpoint_px, cfg.snap_radius_px)
    if start is None:
        raise ValueError(f"no cable pixel within {cfg.snap_radius_px} px of the endpoint {endpoint_px}")
    h, w = mask.shape
    parent: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    frontier = [start]
    layer = 0
    end = TraceEnd.END_OF_MASK
    stop_layer = [start]
    while frontier:
        nxt: list[tuple[int, int]] = []
        for v, u in frontier:
            for dv, du in _NB8:
                q = (v + dv, u + du)
                if 0 <= q[0] < h and 0 <= q[1] < w and mask[q] and q not in parent:
                    parent[q] = (v, u)
                    nxt.append(q)
        layer += 1
        if not nxt:
            break
        stop_layer = nxt
        if layer > cfg.warmup_px:
            vs = [p[0] for p in nxt]
            us = [p[1] for p in nxt]
            if max(max(vs) - min(vs), max(us) - min(us)) + 1 > cfg.frontier_box_px:
                end = TraceEnd.CROSSING
                break
        frontier = nxt
    # The path runs to the frontier pixel nearest the frontier's centroid (the middle of the cable there).
    arr = np.array(stop_layer, dtype=np.float64)
    centroid = arr.mean(axis=0)
    tip = stop_layer[int(np.argmin(((arr - centroid) ** 2).sum(axis=1)))]
    if end is TraceEnd.CROSSING:
        # The frontier has spread onto the crossing strand; back up to the last layer still on our own strand.
        tip = parent[tip] or tip
    path = _path_to(parent, tip)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    grasp_s = max(0.0, s[-1] - cfg.backoff_px)
    grasp = _at_arclength(path, s, grasp_s)
    ahead = _at_arclength(path, s, grasp_s + cfg.direction_px)
    d = ahead - grasp
    if np.linalg.norm(d) < 1e-9 and len(path) > 1:
        d = path[-1] - path[0]
    d = d / (np.linalg.norm(d) + 1e-12)
    return TraceResult(
        path,
        end,
        (float(centroid[1]), float(centroid[0])),
        (float(grasp[0]), float(grasp[1])),
        (float(d[0]), float(d[1])),
    )
