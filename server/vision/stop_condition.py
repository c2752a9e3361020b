"""The physical-tracing stop condition on the point cloud (paper §IV-C), with the paper's thresholds.

ENDPOINT if a detected endpoint lies in a 0.1 m cube around the sliding gripper, once no more than 0.4 m of cable
is left to trace. Otherwise crop 3 x 13 x 6 cm in front of and below the gripper, cut it into 1 cm horizontal
slices and count connected components per slice in the image: KNOT if a slice has more than one and the crop
holds >= 1000 points, or if the crop holds >= 2000 points; STRAIGHT otherwise.

Point counts depend on point density, so the thresholds scale with it. A surface patch of area A at range Z
covers A * fx * fy / Z^2 pixels. The paper's numbers hold at the reference density fx0 * fy0 / Z0^2 of its camera:
its 732 x 1142 frames are wider than the PhoXi M's 1032 x 772 mode, so they are crops of its 2064 x 1544 mode
(fx = fy ~ 2210 px), here taken 1.2 m above the table, i.e. 0.75 m from a gripper dangling the cable 0.45 m up.
Every count threshold is multiplied by (fx * fy / Z^2) / (fx0 * fy0 / Z0^2) for the frame and gripper at hand:
the default 1032 x 772 camera (fx = 1105 px) has a quarter of the density, so 1000 and 2000 points become 250
and 500; doubling the range also divides them by 4.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from server.vision.frame import Frame
from server.vision.percept import Keypoint, StopDecision, StopResult


@dataclass(frozen=True)
class StopConditionConfig:
    endpoint_cube_m: float = 0.1  # paper: 0.1 x 0.1 x 0.1 m around the sliding gripper
    endpoint_ignore_over_m: float = 0.4  # paper: ignore endpoint detections while more cable remains
    crop_length_m: float = 0.03  # paper: 3 cm in front of the gripper
    crop_width_m: float = 0.13  # paper: 13 cm across
    crop_depth_m: float = 0.06  # paper: 6 cm below
    # Ours: the crop starts this far in front of the jaw centre, past the jaws themselves (the paper gives no
    # offset; the authors' code started its boxes 2.5-3 cm ahead for their larger fingers).
    crop_front_offset_m: float = 0.01
    slice_m: float = 0.01  # paper: 1 cm horizontal slices
    knot_points: int = 1000  # paper: with several components in a slice
    dense_points: int = 2000  # paper: regardless of components
    min_component_px: int = 8  # the authors' code ignores components up to 8 px
    reference_fx: float = 2210.0
    reference_fy: float = 2210.0
    reference_range_m: float = 0.75

    def density_scale(self, fx: float, fy: float, range_m: float) -> float:
        """Point-count scale of a frame relative to the density the paper's thresholds were set at."""
        return (fx * fy / range_m**2) / (self.reference_fx * self.reference_fy / self.reference_range_m**2)


def _ray_cube_distance(frame: Frame, px: tuple[float, float], center: np.ndarray, half: float) -> float | None:
    """If the camera ray through pixel ``px`` passes through the cube, the distance of its closest point to the
    centre; else None."""
    cam = frame.camera
    r, o = cam.T_base_camera[:3, :3], cam.T_base_camera[:3, 3]
    d = r @ np.array([(px[0] - cam.cx) / cam.fx, (px[1] - cam.cy) / cam.fy, 1.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (center - half - o) / d
        t2 = (center + half - o) / d
    lo = np.nanmax(np.minimum(t1, t2))
    hi = np.nanmin(np.maximum(t1, t2))
    if hi < max(lo, 0.0):
        return None
    t = float(np.clip((center - o) @ d / (d @ d), lo, hi))
    return float(np.linalg.norm(o + t * d - center))


def _frame_axes(front: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.array([front[0], front[1], 0.0], dtype=np.float64)
    n = np.linalg.norm(f)
    if n < 1e-9:
        raise ValueError("the slide direction must have a horizontal component")
    f /= n
    return f, np.array([-f[1], f[0], 0.0])


def crop_corners(
    gripper: np.ndarray, front: np.ndarray, cfg: StopConditionConfig = StopConditionConfig()
) -> np.ndarray:
    """The 8 corners (base frame, m) of the box ``evaluate`` counts points in: for drawing and the 3-D view."""
    f, lateral = _frame_axes(front)
    g = np.asarray(gripper, dtype=np.float64)
    xs = (cfg.crop_front_offset_m, cfg.crop_front_offset_m + cfg.crop_length_m)
    ys = (-cfg.crop_width_m / 2, cfg.crop_width_m / 2)
    zs = (-cfg.crop_depth_m, 0.0)
    return np.array([g + x * f + y * lateral + np.array([0.0, 0.0, z]) for x in xs for y in ys for z in zs])


def crop_mask(
    frame: Frame, gripper: np.ndarray, front: np.ndarray, cfg: StopConditionConfig = StopConditionConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """The valid pixels whose points lie in the box of ``crop_corners`` (H x W), and every pixel's height
    relative to the gripper (m). On the organized frame: ``sgtm bench pointcloud`` measured it against open3d's
    oriented-box crop (docs/pointcloud.md)."""
    f, lateral = _frame_axes(front)
    rel = frame.points.astype(np.float64) - np.asarray(gripper, dtype=np.float64)
    x, y, z = rel @ f, rel @ lateral, rel[..., 2]
    in_crop = (
        frame.valid
        & (x >= cfg.crop_front_offset_m)
        & (x <= cfg.crop_front_offset_m + cfg.crop_length_m)
        & (np.abs(y) <= cfg.crop_width_m / 2)
        & (z <= 0.0)
        & (z >= -cfg.crop_depth_m)
    )
    return in_crop, z


def evaluate(
    frame: Frame,
    gripper: np.ndarray,
    front: np.ndarray,
    remaining_m: float,
    endpoints: Sequence[Keypoint],
    cfg: StopConditionConfig = StopConditionConfig(),
) -> StopResult:
    """Classify the cable ahead of the sliding gripper at ``gripper`` (base frame), sliding along ``front``."""
    g = np.asarray(gripper, dtype=np.float64)
    z_range = max(frame.camera.depth_of(g), 1e-3)
    scale = cfg.density_scale(frame.camera.fx, frame.camera.fy, z_range)
    knot_needed = max(1, round(cfg.knot_points * scale))
    dense_needed = max(1, round(cfg.dense_points * scale))
    min_px = max(1, round(cfg.min_component_px * scale))
    if remaining_m <= cfg.endpoint_ignore_over_m:
        half = cfg.endpoint_cube_m / 2
        near = []
        for e in endpoints:
            if e.point is not None:
                if np.all(np.abs(np.asarray(e.point) - g) <= half):
                    near.append(float(np.linalg.norm(np.asarray(e.point) - g)))
            else:
                # No depth at the detection (a projector shadow): the endpoint lies somewhere on its pixel's ray.
                d = _ray_cube_distance(frame, e.px, g, half)
                if d is not None:
                    near.append(d)
        if near:
            return StopResult(StopDecision.ENDPOINT, 0, (), knot_needed, dense_needed, min(near))
    in_crop, z = crop_mask(frame, g, front, cfg)
    n_points = int(np.count_nonzero(in_crop))
    components: list[int] = []
    if n_points:
        vs, us = np.nonzero(in_crop)
        v0, v1, u0, u1 = vs.min(), vs.max() + 1, us.min(), us.max() + 1
        zc = z[v0:v1, u0:u1]
        crop = in_crop[v0:v1, u0:u1]
        n_slices = round(cfg.crop_depth_m / cfg.slice_m)
        for k in range(n_slices):
            sl = (crop & (zc <= -k * cfg.slice_m) & (zc > -(k + 1) * cfg.slice_m)).astype(np.uint8)
            _, _, stats, _ = cv2.connectedComponentsWithStats(sl, connectivity=4)
            components.append(int(np.count_nonzero(stats[1:, cv2.CC_STAT_AREA] >= min_px)))
    multi = any(c > 1 for c in components)
    knot = (multi and n_points >= knot_needed) or n_points >= dense_needed
    return StopResult(
        StopDecision.KNOT if knot else StopDecision.STRAIGHT, n_points, tuple(components), knot_needed, dense_needed
    )
