"""Classical knot detection from crossing structure: junction clusters of the skeleton, checked in depth.

A crossing shows in the skeleton as one or two junction pixels; it is kept if the depth around it spans two
strand levels (one strand over the other). Crossings close together form a knot; the knot's box covers
the skeleton branches that run between its crossings (its loops), so it matches the extent of the knot, and its
class follows the crossing count: 3 for an overhand knot, 4 or more for a figure-eight. A cluster that more than
two branches leave is slack crossing itself, not a knot (a knot is one strand in and out). Pull points are two
branch pixels clear of the crossings, as far apart as possible: pulling them apart opens the knot's loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from server.core import Knot
from server.vision.frame import Frame
from server.vision.percept import KnotDetection
from server.vision.skeleton import ends, junctions


@dataclass(frozen=True)
class KnotConfig:
    junction_merge_px: float = 9.0  # junction pixels of one crossing lie within this distance
    crossing_merge_px: float = 14.0  # candidates this close (1.5 cm on the table) are one crossing
    arm_radius_px: float = 11.0  # disc sampled for the strands' depths
    min_step_m: float = 0.003  # over and under strands differ by at least this much in depth
    # On the table a strand lying on another stands out in height: its top is ~3 radii up instead of 2. This finds
    # the shallow-angle crossings whose skeleton shows no junction (two strands overlapping lengthwise).
    table_z_m: float = 0.0
    stacked_height_m: float = 0.0065
    max_stacked_height_m: float = 0.03  # higher than this is cable in the air, not a pile on the table
    min_stacked_px: int = 12
    plug_clear_px: int = 14  # stacked blobs this close to a skeleton end are the plug there
    link_px: float = 70.0  # crossings closer than this (about 7.5 cm on the table) belong to one knot
    min_crossings: int = 3  # an overhand knot has three
    # A knot in one cable is one strand going in and coming out: at most two skeleton branches leave its
    # crossings. Slack lying across itself is several strands passing through, so more leave (measured on 36
    # held-out start states: 18 of the 19 true knots found show 2, 27 of the 31 false ones 3-9).
    max_exits: int = 2
    figure8_crossings: int = 4
    clear_px: float = 12.0  # pull points stay this far from any crossing
    box_pad_px: float = 4.0
    max_box_px: float = 260.0  # larger clusters are slack piles, not one knot


@dataclass(frozen=True)
class Crossing:
    px: np.ndarray  # (u, v)
    step_m: float  # depth difference between the strands


def _clusters(points: np.ndarray, radius: float) -> list[np.ndarray]:
    """Single-linkage groups of 2-D points (indices), for small point sets."""
    n = len(points)
    label = -np.ones(n, dtype=int)
    groups: list[np.ndarray] = []
    for i in range(n):
        if label[i] >= 0:
            continue
        label[i] = len(groups)
        stack, members = [i], [i]
        while stack:
            j = stack.pop()
            near = np.flatnonzero((np.linalg.norm(points - points[j], axis=1) <= radius) & (label < 0))
            label[near] = label[i]
            stack.extend(near.tolist())
            members.extend(near.tolist())
        groups.append(np.array(members))
    return groups


def _stacked(frame: Frame, mask: np.ndarray, skel: np.ndarray, cfg: KnotConfig) -> list[Crossing]:
    """Crossings on the table found by height: blobs of cable pixels standing a strand above the table, away from
    the cable's free ends (a plug stands as high as a crossing)."""
    z = frame.points[..., 2] - cfg.table_z_m
    high = (mask & frame.valid & (z >= cfg.stacked_height_m) & (z <= cfg.max_stacked_height_m)).astype(np.uint8)
    for v, u in ends(skel):
        cv2.circle(high, (int(u), int(v)), cfg.plug_clear_px, 0, -1)
    n, _, stats, cents = cv2.connectedComponentsWithStats(high, connectivity=8)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] >= cfg.min_stacked_px:
            out.append(Crossing(cents[k].astype(np.float64), cfg.stacked_height_m - 0.005))
    return out


def crossings(frame: Frame, mask: np.ndarray, skel: np.ndarray, cfg: KnotConfig = KnotConfig()) -> list[Crossing]:
    """Crossings of the cable in the image: skeleton junctions confirmed by a depth step between the strands,
    joined with stacked-strand blobs on the table (one crossing where both methods see it)."""
    found = _junction_crossings(frame, mask, skel, cfg) + _stacked(frame, mask, skel, cfg)
    if not found:
        return []
    # A crossing can show as two junction clusters and a stacked blob a few pixels apart: one crossing each.
    pts = np.array([c.px for c in found])
    return [
        Crossing(pts[g].mean(axis=0), max(found[i].step_m for i in g)) for g in _clusters(pts, cfg.crossing_merge_px)
    ]


def _junction_crossings(frame: Frame, mask: np.ndarray, skel: np.ndarray, cfg: KnotConfig) -> list[Crossing]:
    junction_px = junctions(skel)
    if len(junction_px) == 0:
        return []
    out = []
    h, w = mask.shape
    r1 = cfg.arm_radius_px
    for group in _clusters(junction_px[:, ::-1].astype(np.float64), cfg.junction_merge_px):
        c = junction_px[group][:, ::-1].mean(axis=0)  # (u, v)
        u0, u1 = max(0, int(c[0] - r1)), min(w, int(c[0] + r1) + 1)
        v0, v1 = max(0, int(c[1] - r1)), min(h, int(c[1] + r1) + 1)
        gu, gv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
        d2 = (gu - c[0]) ** 2 + (gv - c[1]) ** 2
        ring = (d2 <= r1**2) & mask[v0:v1, u0:u1] & (frame.depth[v0:v1, u0:u1] > 0)
        z = frame.points[v0:v1, u0:u1, 2][ring]
        if len(z) < 8:
            continue
        step = float(np.percentile(z, 95) - np.percentile(z, 5))
        if step >= cfg.min_step_m:
            out.append(Crossing(c, step))
    return out


def detect(frame: Frame, mask: np.ndarray, skel: np.ndarray, cfg: KnotConfig = KnotConfig()) -> list[KnotDetection]:
    """Knot detections, best first."""
    xs = crossings(frame, mask, skel, cfg)
    if len(xs) < cfg.min_crossings:
        return []
    centres = np.array([x.px for x in xs])
    # Skeleton branches: the skeleton with small discs cut out at every crossing.
    cut = skel.copy()
    h, w = skel.shape
    disc = int(np.ceil(cfg.junction_merge_px))
    for u, v in centres.astype(int):
        cv2.circle(cut.view(np.uint8), (int(u), int(v)), disc, 0, -1)
    _, labels = cv2.connectedComponents(cut.astype(np.uint8), connectivity=8)
    # Which crossings each branch touches (branch pixels just outside a crossing's disc), and whether every free
    # end of the branch is at a crossing (else it is a tail that leaves the knot).
    touches: dict[int, set[int]] = {}
    for k, (u, v) in enumerate(centres.astype(int)):
        u0, u1, v0, v1 = max(0, u - disc - 3), min(w, u + disc + 4), max(0, v - disc - 3), min(h, v + disc + 4)
        for b in np.unique(labels[v0:v1, u0:u1]):
            if b:
                touches.setdefault(int(b), set()).add(k)
    tail: set[int] = set()
    for v, u in ends(cut):
        if np.min(np.linalg.norm(centres - (u, v), axis=1)) > disc + 3:
            tail.add(int(labels[v, u]))
    out = []
    for group in _clusters(centres, cfg.link_px):
        if len(group) < cfg.min_crossings:
            continue
        members = set(group.tolist())
        exits = sum(1 for b, ks in touches.items() if ks & members and (b in tail or not ks <= members))
        if exits > cfg.max_exits:
            continue
        branches = [b for b, ks in touches.items() if ks <= members and b not in tail]
        pix = [centres[group]]
        for b in branches:
            vs, us = np.nonzero(labels == b)
            pix.append(np.stack([us, vs], axis=1).astype(np.float64))
        allpix = np.vstack(pix)
        u0, v0 = allpix.min(axis=0) - cfg.box_pad_px
        u1, v1 = allpix.max(axis=0) + cfg.box_pad_px
        if max(u1 - u0, v1 - v0) > cfg.max_box_px:
            continue
        box = (float(max(0, u0)), float(max(0, v0)), float(min(w - 1, u1)), float(min(h - 1, v1)))
        cls = Knot.FIGURE8 if len(group) >= cfg.figure8_crossings else Knot.OVERHAND
        pulls = _pull_points(allpix[len(group) :], centres[group], cfg)
        if pulls is None:
            c = centres[group].mean(axis=0)
            pulls = ((float(c[0]) - 5, float(c[1])), (float(c[0]) + 5, float(c[1])))
        steps = np.mean([xs[i].step_m for i in group])
        score = min(1.0, 0.55 + 0.1 * len(group)) * min(1.0, steps / (2 * cfg.min_step_m))
        out.append(KnotDetection(box, cls, score, pulls))
    out.sort(key=lambda k: -k.score)
    return out


def _pull_points(branch_px: np.ndarray, centres: np.ndarray, cfg: KnotConfig):
    if len(branch_px) < 2:
        return None
    d = np.min(np.linalg.norm(branch_px[:, None, :] - centres[None, :, :], axis=-1), axis=1)
    cand = branch_px[d >= cfg.clear_px]
    if len(cand) < 2:
        cand = branch_px
    if len(cand) > 400:
        cand = cand[:: len(cand) // 400 + 1]
    dd = np.linalg.norm(cand[:, None, :] - cand[None, :, :], axis=-1)
    a, b = np.unravel_index(int(np.argmax(dd)), dd.shape)
    pa, pb = sorted([tuple(cand[a]), tuple(cand[b])])
    return (float(pa[0]), float(pa[1])), (float(pb[0]), float(pb[1]))


def pull_points_in_box(
    frame: Frame,
    mask: np.ndarray,
    skel: np.ndarray,
    box: tuple[float, float, float, float],
    cfg: KnotConfig = KnotConfig(),
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The analytic pull points of a knot box found by another detector: the skeleton inside the box, clear of
    the crossings there, its two pixels farthest apart (the box's centre ± 5 px when it holds no cable)."""
    u0, v0, u1, v1 = box
    vs, us = np.nonzero(skel)
    inside = (us >= u0) & (us <= u1) & (vs >= v0) & (vs <= v1)
    pix = np.stack([us[inside], vs[inside]], axis=1).astype(np.float64)
    xs = [c.px for c in crossings(frame, mask, skel, cfg) if u0 <= c.px[0] <= u1 and v0 <= c.px[1] <= v1]
    centres = np.array(xs) if xs else np.array([[(u0 + u1) / 2, (v0 + v1) / 2]])
    pulls = _pull_points(pix, centres, cfg)
    if pulls is None:
        c = ((u0 + u1) / 2, (v0 + v1) / 2)
        return (c[0] - 5, c[1]), (c[0] + 5, c[1])
    return pulls
