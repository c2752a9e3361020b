"""Ground-truth perception labels of a simulated frame: endpoints, knot boxes with pull points, crossings.

Everything is derived from the cable centreline, the topology's knot intervals K(c) and the renderer's per-pixel
arclength map, so the labels agree with what the frame shows. ``labels.json`` holds them in the same schema that
``sgtm perceive`` prints, plus the extra ground truth (3-D points, arclengths, visibility, crossings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.core import Knot
from server.sim import topology
from server.sim.cable import CableConfig
from server.sim.render import Capture, PixelKind
from server.sim.topology import Topology


@dataclass(frozen=True)
class LabelConfig:
    """How visibility and graspability are judged."""

    visible_window_m: float = 0.03  # a plug pixel counts if it shows cable within this arclength of the end
    visible_fraction: float = 0.25  # of the plug's projected disc
    box_pad_px: float = 2.0
    # A pull point must be seen from above and leave room for the cage: no other strand (farther than
    # ``strand_gap_m`` along the cable) within ``clearance_m`` in the table plane.
    clearance_m: float = 0.012
    strand_gap_m: float = 0.05
    min_pull_separation_m: float = 0.05  # along the cable


def _arclength(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _shows(capture: Capture, uv: np.ndarray, s: float, window_m: float) -> bool:
    """Whether the pixel at uv shows the cable within ``window_m`` of arclength s."""
    h, w = capture.kind.shape
    u, v = round(uv[0]), round(uv[1])
    if not (0 <= u < w and 0 <= v < h):
        return False
    a = capture.arclength[v, u]
    return bool(np.isfinite(a) and abs(a - s) <= window_m)


def endpoint_labels(points: np.ndarray, capture: Capture, cable: CableConfig, cfg: LabelConfig) -> list[dict]:
    cam = capture.camera
    uv, depth = cam.project(points[[0, -1]])
    s = _arclength(points)
    h, w = capture.kind.shape
    out = []
    for k, (end, conn) in enumerate(zip((0, len(points) - 1), cable.connectors, strict=True)):
        u, v = uv[k]
        in_frame = bool(0 <= u < w and 0 <= v < h and depth[k] > 0)
        r_px = max(1.5, conn.radius_m * cam.intrinsics.fx / max(depth[k], 1e-6))
        visible = False
        if in_frame:
            u0, u1 = max(0, int(u - r_px)), min(w, int(u + r_px) + 1)
            v0, v1 = max(0, int(v - r_px)), min(h, int(v + r_px) + 1)
            gu, gv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
            disc = (gu - u) ** 2 + (gv - v) ** 2 <= r_px**2
            arc = capture.arclength[v0:v1, u0:u1][disc]
            near = np.isfinite(arc) & (np.abs(arc - s[end]) <= cfg.visible_window_m)
            visible = bool(disc.sum() and near.mean() >= cfg.visible_fraction)
        out.append(
            {
                "px": [round(float(u), 2), round(float(v), 2)],
                "score": 1.0,
                "point": [round(float(x), 5) for x in points[end]],
                "end": conn.name,
                "s_m": round(float(s[end]), 4),
                "in_frame": in_frame,
                "visible": visible,
            }
        )
    return out


def _pull_points(points: np.ndarray, s: np.ndarray, lo: int, hi: int, capture: Capture, cfg: LabelConfig) -> list[int]:
    """Two vertices inside the knot interval that a cage can take, as far apart in the image as possible."""
    cam = capture.camera
    idx = np.arange(lo, hi + 1)
    uv, _ = cam.project(points[idx])
    visible = np.array([_shows(capture, uv[k], s[i], 0.01) for k, i in enumerate(idx)])
    xy = points[:, :2]
    clear = np.empty(len(idx))
    for k, i in enumerate(idx):
        other = np.abs(s - s[i]) > cfg.strand_gap_m
        clear[k] = np.min(np.linalg.norm(xy[other] - xy[i], axis=1)) if other.any() else np.inf
    for need_visible, min_clear in ((True, cfg.clearance_m), (True, cfg.clearance_m / 2), (True, 0.0), (False, 0.0)):
        ok = (visible | (not need_visible)) & (clear >= min_clear)
        cand = idx[ok]
        if len(cand) < 2:
            continue
        cuv = uv[ok]
        d = np.linalg.norm(cuv[:, None, :] - cuv[None, :, :], axis=-1)
        d[np.abs(s[cand][:, None] - s[cand][None, :]) < cfg.min_pull_separation_m] = -1.0
        a, b = np.unravel_index(int(np.argmax(d)), d.shape)
        if d[a, b] > 0:
            return sorted([int(cand[a]), int(cand[b])])
    return [lo, hi]


def knot_labels(
    points: np.ndarray, topo: Topology, capture: Capture, cable: CableConfig, cfg: LabelConfig
) -> list[dict]:
    cam = capture.camera
    s = _arclength(points)
    total = s[-1]
    h, w = capture.kind.shape
    out = []
    for a, b, t in topo.intervals:
        lo = int(np.searchsorted(s, a * total, side="left"))
        hi = min(len(points) - 1, int(np.searchsorted(s, b * total, side="right")) - 1)
        lo = min(lo, len(points) - 2)
        hi = max(hi, lo + 1)
        uv, depth = cam.project(points[lo : hi + 1])
        pad = cable.radius_m * cam.intrinsics.fx / float(np.min(depth)) + cfg.box_pad_px
        u0, v0 = np.min(uv, axis=0) - pad
        u1, v1 = np.max(uv, axis=0) + pad
        u0, u1 = float(np.clip(u0, 0, w - 1)), float(np.clip(u1, 0, w - 1))
        v0, v1 = float(np.clip(v0, 0, h - 1)), float(np.clip(v1, 0, h - 1))
        if u1 <= u0 or v1 <= v0:
            continue  # the knot lies outside the frame
        pulls = _pull_points(points, s, lo, hi, capture, cfg)
        puv, _ = cam.project(points[pulls])
        out.append(
            {
                "box": [round(u0, 2), round(v0, 2), round(u1, 2), round(v1, 2)],
                "class": str(Knot.of_knot_type(t) or "other"),
                "score": 1.0,
                "pull_points": [[round(float(x), 2) for x in p] for p in puv],
                "knot_type": t,
                "interval_s": [round(a, 5), round(b, 5)],
                "pull_points_s_m": [round(float(s[i]), 4) for i in pulls],
                "pull_points_3d": [[round(float(x), 5) for x in points[i]] for i in pulls],
            }
        )
    return out


def crossing_labels(points: np.ndarray, capture: Capture) -> list[dict]:
    """Image-plane self-crossings with which strand is over (nearer the camera)."""
    uv, depth = capture.camera.project(points)
    s = _arclength(points)
    out = []
    for a, b, a_over in topology.planar_crossings(uv, -depth):
        ia = int(a)
        pix = uv[ia] + (a - ia) * (uv[min(ia + 1, len(uv) - 1)] - uv[ia])
        sa, sb = np.interp(a, np.arange(len(s)), s), np.interp(b, np.arange(len(s)), s)
        over, under = (sa, sb) if a_over else (sb, sa)
        out.append(
            {
                "px": [round(float(pix[0]), 2), round(float(pix[1]), 2)],
                "over_s_m": round(float(over), 4),
                "under_s_m": round(float(under), 4),
                "over_visible": _shows(capture, pix, float(over), 0.02),
            }
        )
    return out


def scene_labels(
    points: np.ndarray, topo: Topology, capture: Capture, cable: CableConfig, cfg: LabelConfig | None = None
) -> dict:
    """Every label of one frame as the JSON-ready dict written to ``labels.json``."""
    cfg = cfg or LabelConfig()
    p = np.asarray(points, dtype=np.float64)
    return {
        "endpoints": endpoint_labels(p, capture, cable, cfg),
        "knots": knot_labels(p, topo, capture, cable, cfg),
        "crossings": crossing_labels(p, capture),
        "topology": topo.to_dict(),
        "shape": list(capture.kind.shape),
        "cable_pixels": int(np.count_nonzero(capture.kind == PixelKind.CABLE)),
    }
