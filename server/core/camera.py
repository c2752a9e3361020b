"""Pinhole camera models: the intrinsics of a delivered (possibly cropped) frame, and those intrinsics posed in
the robot base frame, which is what perception needs to go between pixels and points."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the delivered frame (pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, Any]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width, "height": self.height}

    @classmethod
    def from_dict(cls, k: dict[str, Any]) -> Intrinsics:
        return cls(float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]), int(k["width"]), int(k["height"]))


@dataclass(frozen=True)
class CameraModel(Intrinsics):
    """Intrinsics plus the camera pose in the robot base frame (``T_base_camera``, 4 x 4)."""

    T_base_camera: np.ndarray  # 4 x 4

    @classmethod
    def posed(cls, k: Intrinsics, T_base_camera: np.ndarray) -> CameraModel:
        return cls(k.fx, k.fy, k.cx, k.cy, k.width, k.height, np.asarray(T_base_camera, dtype=np.float64))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraModel:
        """From ``{"intrinsics": {...}, "T_base_camera": 4 x 4}`` (the camera.json of a capture)."""
        t = np.asarray(d["T_base_camera"], dtype=np.float64)
        if t.shape != (4, 4):
            raise ValueError(f"T_base_camera must be 4 x 4, got {t.shape}")
        return cls.posed(Intrinsics.from_dict(d["intrinsics"]), t)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Base-frame points (..., 3) to pixels (..., 2) as (u, v) and depth along the optical axis."""
        r, o = self.T_base_camera[:3, :3], self.T_base_camera[:3, 3]
        p = (np.asarray(points, dtype=np.float64) - o) @ r
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)
        return uv, z

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """An organized cloud (H x W x 3, base frame, float32) from a depth image; invalid pixels are zeros."""
        h, w = depth.shape
        v, u = np.mgrid[0:h, 0:w]
        z = depth.astype(np.float64)
        cam = np.stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], axis=-1)
        pts: np.ndarray = cam @ self.T_base_camera[:3, :3].T + self.T_base_camera[:3, 3]
        pts[z <= 0] = 0.0
        return pts.astype(np.float32)

    def depth_of(self, point: np.ndarray) -> float:
        """Distance of a base-frame point from the camera along the optical axis."""
        return float(self.project(np.asarray(point))[1])
