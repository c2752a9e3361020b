"""A camera frame as perception sees it: depth, intensity, organized cloud and the camera that took it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics of the delivered frame and the camera pose in the robot base frame."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_base_camera: np.ndarray  # 4 x 4

    @classmethod
    def from_dict(cls, d: dict) -> CameraModel:
        k = d["intrinsics"]
        t = np.asarray(d["T_base_camera"], dtype=np.float64)
        if t.shape != (4, 4):
            raise ValueError(f"T_base_camera must be 4 x 4, got {t.shape}")
        return cls(float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]), int(k["width"]),
                   int(k["height"]), t)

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
        pts = cam @ self.T_base_camera[:3, :3].T + self.T_base_camera[:3, 3]
        pts[z <= 0] = 0.0
        return pts.astype(np.float32)

    def depth_of(self, point: np.ndarray) -> float:
        """Distance of a base-frame point from the camera along the optical axis."""
        return float(self.project(np.asarray(point))[1])


@dataclass(frozen=True)
class Frame:
    """One overhead capture. Depth 0 marks invalid pixels; so do all-zero points."""

    depth: np.ndarray  # H x W float32 metres
    gray: np.ndarray  # H x W uint8
    points: np.ndarray  # H x W x 3 float32, robot base frame
    camera: CameraModel
    # Simulator ground truth (the labels.json schema) when the frame is simulated. Only the oracle backend and
    # scoring read it, never the policy.
    truth: dict | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.gray.shape  # type: ignore[return-value]

    @property
    def valid(self) -> np.ndarray:
        return self.depth > 0
