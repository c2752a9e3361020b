"""The overhead PhoXi-like camera: intrinsics, pose in the robot base frame, frame crop and per-pixel rays."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from server.core import Intrinsics


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole camera looking straight down at the table. Defaults: PhoXi 3D Scanner M in its 1032 x 772 mode.

    Image axes: u (column) runs toward the robot's right (-y), v (row) toward the robot (-x), so the robot is at
    the bottom of the frame as in the paper's images.
    """

    width: int = 1032
    height: int = 772
    fx: float = 1105.0
    fy: float = 1105.0
    cx: float | None = None  # None: the image centre
    cy: float | None = None
    position_m: tuple[float, float, float] = (0.45, 0.0, 1.2)  # 1.2 m above the workspace centre
    yaw_rad: float = 0.0  # rotation of the image about the optical axis
    # (row0, col0, height, width) of the native frame to keep; the paper used a 732 x 1142 crop of its camera.
    crop: tuple[int, int, int, int] | None = None
    # Structured light: the projector sits beside the camera; surfaces it cannot see get no depth (shadowing).
    projector_offset_m: tuple[float, float, float] = (0.2, 0.0, 0.0)  # in the camera frame
    min_range_m: float = 0.3
    max_range_m: float = 2.5

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise ValueError("camera width, height, fx and fy must be positive")
        if self.crop is not None:
            r0, c0, h, w = self.crop
            if r0 < 0 or c0 < 0 or h <= 0 or w <= 0 or r0 + h > self.height or c0 + w > self.width:
                raise ValueError(f"crop {self.crop} does not fit the {self.width} x {self.height} frame")


def _pose(position: np.ndarray, yaw: float) -> np.ndarray:
    """T_base_camera: camera z down the optical axis (-z of the base), x toward -y, y toward -x at yaw 0."""
    c, s = np.cos(yaw), np.sin(yaw)
    x_cam = np.array([-s, -c, 0.0])
    y_cam = np.array([-c, s, 0.0])
    z_cam = np.array([0.0, 0.0, -1.0])
    t = np.eye(4)
    t[:3, :3] = np.stack([x_cam, y_cam, z_cam], axis=1)
    t[:3, 3] = position
    return t


@dataclass
class Camera:
    """A configured camera: intrinsics of the delivered frame, its pose, and the cached ray of every pixel."""

    cfg: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        c = self.cfg
        cx = (c.width - 1) / 2 if c.cx is None else c.cx
        cy = (c.height - 1) / 2 if c.cy is None else c.cy
        r0, c0, h, w = c.crop if c.crop is not None else (0, 0, c.height, c.width)
        self.intrinsics = Intrinsics(c.fx, c.fy, cx - c0, cy - r0, w, h)
        self.T_base_camera = _pose(np.asarray(c.position_m, dtype=np.float64), c.yaw_rad)
        self.rotation = self.T_base_camera[:3, :3].copy()
        self.origin = self.T_base_camera[:3, 3].copy()
        self.projector_origin = self.origin + self.rotation @ np.asarray(c.projector_offset_m, dtype=np.float64)
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
        ray_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
        # Base-frame ray per pixel, scaled so the ray parameter equals depth along the optical axis.
        self.rays = np.ascontiguousarray(ray_cam @ self.rotation.T)

    @property
    def shape(self) -> tuple[int, int]:
        return self.intrinsics.height, self.intrinsics.width

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Base-frame points (..., 3) to pixels (..., 2) as (u, v) and their depth along the optical axis."""
        p = (np.asarray(points, dtype=np.float64) - self.origin) @ self.rotation
        z = p[..., 2]
        k = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([k.fx * p[..., 0] / z + k.cx, k.fy * p[..., 1] / z + k.cy], axis=-1)
        return uv, z

    def deproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) with depth to base-frame points (..., 3)."""
        uv = np.asarray(uv, dtype=np.float64)
        d = np.asarray(depth, dtype=np.float64)
        k = self.intrinsics
        cam = np.stack([(uv[..., 0] - k.cx) / k.fx * d, (uv[..., 1] - k.cy) / k.fy * d, d], axis=-1)
        return cam @ self.rotation.T + self.origin

    def to_dict(self) -> dict:
        """What ``camera.json`` holds: intrinsics, extrinsics and frame shape."""
        return {
            "intrinsics": self.intrinsics.to_dict(),
            "T_base_camera": self.T_base_camera.tolist(),
            "shape": list(self.shape),
            "projector_offset_m": list(self.cfg.projector_offset_m),
            "model": "pinhole, no distortion",
        }
