"""Classical endpoint detection: free ends of the cable mask's skeleton, checked against depth.

A skeleton end is a cable end only if the cable really stops there: not at the frame border, and not where it
disappears under something nearer the camera (a gripper), which the depth just beyond the end shows.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from server.vision.frame import Frame
from server.vision.percept import Keypoint
from server.vision.skeleton import ends, walk


@dataclass(frozen=True)
class EndpointConfig:
    border_px: int = 4  # ends this close to the frame edge are where the frame cuts the cable
    direction_px: int = 10  # skeleton length used for the direction at an end
    lookahead_px: tuple[int, int] = (3, 14)  # range beyond the end searched for an occluder
    occluder_height_m: float = 0.015  # something this much above the end, just past it, hides the cable
    lookahead_cone_rad: tuple[float, ...] = (0.0, -0.5, 0.5)  # directions searched, about the cable's own
    depth_window_px: int = 3  # depth of an end: median of valid depth within this radius
    depth_search_px: int = 25  # without depth there, the nearest valid depth this far back along the cable
    min_branch_px: int = 6
    cable_width_px: float = 4.6  # at the table, for the plug-width score
    plug_width_ratio: float = 1.6  # an end this much wider than the cable is a plug
    plug_search_px: int = 6
    max_height_m: float = 0.7  # ends above this are not on or above the table


def cable_point(frame: Frame, mask: np.ndarray, v: int, u: int, r: int) -> np.ndarray | None:
    """3-D point of the cable at an end pixel: median over the valid cable pixels around it (None if none)."""
    h, w = frame.shape
    win = (slice(max(0, v - r), min(h, v + r + 1)), slice(max(0, u - r), min(w, u + r + 1)))
    ok = (frame.depth[win] > 0) & mask[win]
    if not ok.any():
        return None
    return np.median(frame.points[win][ok], axis=0).astype(np.float64)


def _occluded(frame: Frame, v: int, u: int, d: np.ndarray, p: np.ndarray | None, cfg: EndpointConfig) -> bool:
    """Whether the cable runs on past a skeleton end, out of the frame or under something higher (a gripper):
    searched in a cone about the cable's direction, since the occluder's near edge may lie in its projector
    shadow (no depth) straight ahead."""
    h, w = frame.shape
    for ang in cfg.lookahead_cone_rad:
        c, s_ = np.cos(ang), np.sin(ang)
        dv, du = c * d[0] - s_ * d[1], s_ * d[0] + c * d[1]
        for step in range(cfg.lookahead_px[0], cfg.lookahead_px[1] + 1):
            a, b = round(v + dv * step), round(u + du * step)
            if not (0 <= a < h and 0 <= b < w):
                if ang == 0.0:
                    return True  # the cable runs out of the frame
                break
            if p is not None and frame.depth[a, b] > 0 and frame.points[a, b, 2] > p[2] + cfg.occluder_height_m:
                return True
    return False


def detect(frame: Frame, mask: np.ndarray, skel: np.ndarray, cfg: EndpointConfig = EndpointConfig()) -> list[Keypoint]:
    """Endpoints (u, v) with 3-D points and scores, best first."""
    h, w = mask.shape
    width = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
    out: list[Keypoint] = []
    for v, u in ends(skel):
        if v < cfg.border_px or u < cfg.border_px or v >= h - cfg.border_px or u >= w - cfg.border_px:
            continue
        path, _ = walk(skel, (v, u), 200)
        if len(path) < cfg.min_branch_px:
            continue
        k = min(len(path) - 1, cfg.direction_px)
        d = (path[0] - path[k]).astype(np.float64)
        d /= np.linalg.norm(d) + 1e-12  # (dv, du) pointing out of the cable
        p = cable_point(frame, mask, int(v), int(u), cfg.depth_window_px)
        if p is None:
            # No depth at the end itself (a projector shadow, a grazing plug): take the nearest cable depth back
            # along the skeleton.
            for a, b in path[: cfg.depth_search_px]:
                p = cable_point(frame, mask, int(a), int(b), 1)
                if p is not None:
                    break
        if p is not None and p[2] > cfg.max_height_m:
            continue
        if _occluded(frame, v, u, d, p, cfg):
            continue
        # Longer clean branches, plug-wide ends and ends whose depth could be checked score higher.
        r = cfg.plug_search_px
        win = width[max(0, v - r) : v + r + 1, max(0, u - r) : u + r + 1]
        plug = float(np.max(win)) * 2 / cfg.cable_width_px
        px = (float(u), float(v))
        if plug >= cfg.plug_width_ratio:
            # Thinning stops short inside a plug's disc: the plug's centre is the widest point of the mask there.
            dv, du = np.unravel_index(int(np.argmax(win)), win.shape)
            px = (float(max(0, u - r) + du), float(max(0, v - r) + dv))
        score = min(1.0, 0.5 + len(path) / 200) * (1.0 if plug >= cfg.plug_width_ratio else 0.9)
        score *= 1.0 if p is not None else 0.7
        point = (float(p[0]), float(p[1]), float(p[2])) if p is not None else None
        out.append(Keypoint(px, score, point))
    out.sort(key=lambda k: -k.score)
    return out
