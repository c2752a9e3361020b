"""The analytic grasp planner (paper §IV-B): a collision-free top-down jaw pose on the cable near a requested
pixel, aligned with the cable, clear of neighbouring strands and of the other gripper.

Works on the frame's organized point cloud and cable mask only, so it is the same on sim and hardware.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from server.sgtm.config import GraspConfig
from server.vision.frame import Frame


class NoGrasp(RuntimeError):
    """No graspable cable point near the request, or (``unreachable``) none the arms can reach."""

    def __init__(self, message: str, unreachable: bool = False) -> None:
        super().__init__(message)
        self.unreachable = unreachable


@dataclass(frozen=True)
class Grasp:
    px: tuple[float, float]  # (u, v) of the chosen cable pixel
    point: np.ndarray  # (3,) cable centreline point in the base frame
    yaw: float  # wrist angle that puts the jaw passage along the cable
    axis: np.ndarray  # (3,) unit cable direction at the grasp
    clear: bool  # no foreign strand inside the clearance radius

    def turned(self) -> Grasp:
        """The same grasp with the wrist half a turn round: the jaws are symmetric, the arm's joints are not."""
        return replace(self, yaw=self.yaw + math.pi)

    def to_dict(self) -> dict[str, Any]:
        return {
            "px": [round(float(self.px[0]), 1), round(float(self.px[1]), 1)],
            "point": [round(float(v), 4) for v in self.point],
            "yaw": round(self.yaw, 3),
            "clear": self.clear,
        }


def jaw_yaw(axis: np.ndarray) -> float:
    """Wrist angle whose jaw passage (the gripper's local y) runs along ``axis``, in [-pi/2, pi/2)."""
    yaw = math.atan2(axis[1], axis[0]) - math.pi / 2
    return (yaw + math.pi / 2) % math.pi - math.pi / 2


def strand_pixels(
    frame: Frame, valid: np.ndarray, seed: tuple[int, int], radius_px: int, max_step_m: float
) -> np.ndarray:
    """Pixels (v, u) of the strand through ``seed``: a flood fill over cable pixels whose depth changes by less
    than ``max_step_m`` between neighbours (the code's depth-continuity fill), so it stops at crossings."""
    h, w = valid.shape
    u0, v0 = seed
    # Seed on the strand's ridge (nearest the camera): its edges fall away faster than the step allows.
    win = frame.depth[max(0, v0 - 3) : v0 + 4, max(0, u0 - 3) : u0 + 4]
    ok = valid[max(0, v0 - 3) : v0 + 4, max(0, u0 - 3) : u0 + 4]
    if ok.any():
        dv, du = np.unravel_index(np.argmin(np.where(ok, win, np.inf)), win.shape)
        v0, u0 = max(0, v0 - 3) + int(dv), max(0, u0 - 3) + int(du)
    r0, r1 = max(0, v0 - radius_px), min(h, v0 + radius_px + 1)
    c0, c1 = max(0, u0 - radius_px), min(w, u0 + radius_px + 1)
    depth = np.ascontiguousarray(frame.depth[r0:r1, c0:c1], dtype=np.float32)
    block = np.ones((r1 - r0 + 2, c1 - c0 + 2), np.uint8)
    block[1:-1, 1:-1] = ~valid[r0:r1, c0:c1]
    flags = 8 | cv2.FLOODFILL_MASK_ONLY | (2 << 8)
    cv2.floodFill(depth, block, (u0 - c0, v0 - r0), 0, max_step_m, max_step_m, flags)
    vs, us = np.nonzero(block[1:-1, 1:-1] == 2)
    return np.column_stack([vs + r0, us + c0])


def strand_arclength(frame: Frame, strand: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """Metres of cable from the strand pixel nearest ``seed`` (u, v) to each pixel (v, u) of ``strand``: shortest
    8-connected paths through the strand, each step measured between the pixels' points in the table plane, so a
    stretch that lies curved is measured along its curve. Pixels not connected to the seed get ``inf``."""
    n = len(strand)
    dist = np.full(n, np.inf)
    if n == 0:
        return dist
    v0, u0 = strand.min(axis=0)
    index = np.full(tuple(strand.max(axis=0) - (v0, u0) + 3), -1, dtype=np.int64)
    index[strand[:, 0] - v0 + 1, strand[:, 1] - u0 + 1] = np.arange(n)
    xy = frame.points[strand[:, 0], strand[:, 1], :2].astype(np.float64)
    start = int(np.argmin(np.hypot(strand[:, 1] - seed[0], strand[:, 0] - seed[1])))
    dist[start] = 0.0
    heap = [(0.0, start)]
    steps = [(dv, du) for dv in (-1, 0, 1) for du in (-1, 0, 1) if dv or du]
    while heap:
        d, i = heapq.heappop(heap)
        if d > dist[i]:
            continue
        r, c = strand[i, 0] - v0 + 1, strand[i, 1] - u0 + 1
        for dv, du in steps:
            j = int(index[r + dv, c + du])
            if j < 0:
                continue
            nd = d + math.hypot(xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1])
            if nd < dist[j]:
                dist[j] = nd
                heapq.heappush(heap, (nd, j))
    return dist


def grasp_candidates(
    frame: Frame,
    mask: np.ndarray,
    px: Sequence[float],
    cfg: GraspConfig,
    avoid: Sequence[np.ndarray] = (),
    cable_radius_m: float = 0.0025,
    max_px: float | None = None,
    keep_off_px: Sequence[Sequence[float]] = (),
) -> list[Grasp]:
    """Grasps near pixel ``px``, best first: candidates on the same strand (no crossing in between) within
    ``cfg.search_m``, scored by foreign strands inside the jaws' clearance, then by distance from the request.
    ``avoid`` are points the jaws must keep ``min_gripper_gap_m`` from (the other gripper); ``keep_off_px``
    pixels (detected endpoints, whose plugs the jaws cannot close on) keep ``plug_clearance_m``. Raises
    ``NoGrasp`` when there is none."""
    max_px = cfg.max_px if max_px is None else max_px
    valid = mask & (frame.depth > 0)
    vs, us = np.nonzero(valid)
    if len(us) == 0:
        raise NoGrasp("no cable with depth in the frame")
    d_px = np.hypot(us - px[0], vs - px[1])
    near = int(np.argmin(d_px))
    if d_px[near] > max_px:
        raise NoGrasp(f"no cable with depth within {max_px:.0f} px of ({px[0]:.0f}, {px[1]:.0f})")
    z_cam = float(frame.camera.T_base_camera[2, 3])
    m_per_px = z_cam / frame.camera.fx
    anchor = frame.points[vs[near], us[near]].astype(np.float64)
    reach_px = int((cfg.search_m + cfg.clearance_m + cfg.neighbourhood_m) / m_per_px) + 2
    strand = strand_pixels(frame, valid, (int(us[near]), int(vs[near])), reach_px, cfg.strand_step_m)
    local = np.abs(vs - vs[near]) <= reach_px
    local &= np.abs(us - us[near]) <= reach_px
    pts_l = frame.points[vs[local], us[local]].astype(np.float64)
    s_pts = frame.points[strand[:, 0], strand[:, 1]].astype(np.float64)
    d_anchor = np.linalg.norm(s_pts[:, :2] - anchor[:2], axis=1)
    keep = np.asarray(keep_off_px, dtype=np.float64).reshape(-1, 2)
    plug_px = cfg.plug_clearance_m / m_per_px
    cand = np.flatnonzero(d_anchor <= cfg.search_m)
    if len(keep):
        off = np.hypot(strand[cand, 1, None] - keep[None, :, 0], strand[cand, 0, None] - keep[None, :, 1])
        cand = cand[off.min(axis=1) >= plug_px]
    cand = cand[np.argsort(d_anchor[cand])][:: cfg.candidate_stride]
    scored: list[tuple[float, Grasp]] = []
    for i in cand:
        q = s_pts[i]
        if any(np.linalg.norm(q[:2] - np.asarray(a)[:2]) < cfg.min_gripper_gap_m for a in avoid):
            continue
        hood = s_pts[np.linalg.norm(s_pts[:, :2] - q[:2], axis=1) < cfg.neighbourhood_m]
        if len(hood) < cfg.min_axis_points:
            continue
        centred = hood - hood.mean(axis=0)
        axis = np.linalg.svd(centred[:, :2], full_matrices=False)[2][0]
        # Points within the clearance that are not on this strand: off the local axis, or at another height.
        ring = pts_l[np.linalg.norm(pts_l[:, :2] - q[:2], axis=1) < cfg.clearance_m] - q
        off_axis = np.abs(ring[:, 0] * axis[1] - ring[:, 1] * axis[0])
        foreign = int(
            np.count_nonzero(
                (off_axis > cfg.off_axis_radii * cable_radius_m)
                | (np.abs(ring[:, 2]) > cfg.off_height_radii * cable_radius_m)
            )
        )
        score = foreign + d_anchor[i] / cfg.search_m
        axis3 = np.array([axis[0], axis[1], 0.0])
        scored.append(
            (
                score,
                Grasp(
                    (float(strand[i, 1]), float(strand[i, 0])),
                    q - np.array([0, 0, cable_radius_m + cfg.grasp_depth_m]),
                    jaw_yaw(axis3),
                    axis3,
                    foreign == 0,
                ),
            )
        )
    if not scored:
        raise NoGrasp(f"no grasp near ({px[0]:.0f}, {px[1]:.0f}) clear of the other gripper and the plugs")
    scored.sort(key=lambda sg: sg[0])
    return [g for _, g in scored]


def plan_grasp(
    frame: Frame,
    mask: np.ndarray,
    px: Sequence[float],
    cfg: GraspConfig,
    avoid: Sequence[np.ndarray] = (),
    cable_radius_m: float = 0.0025,
    max_px: float | None = None,
    keep_off_px: Sequence[Sequence[float]] = (),
) -> Grasp:
    """The best of ``grasp_candidates``. Raises ``NoGrasp``."""
    return grasp_candidates(frame, mask, px, cfg, avoid, cable_radius_m, max_px, keep_off_px)[0]
