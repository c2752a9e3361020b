"""The table plane by RANSAC: where the table really is in the base frame, and which points lie on it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.pointcloud.config import CloudConfig, Engine, o3d_cloud, open3d


@dataclass(frozen=True)
class Plane:
    """n . p + d = 0 with n a unit normal pointing up (+z of the base frame)."""

    normal: tuple[float, float, float]
    offset: float
    inlier_fraction: float  # of the points it was fitted to
    rms_m: float  # of the inliers' distances

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed height of each point above the plane (m)."""
        out: np.ndarray = np.asarray(points, dtype=np.float64) @ np.asarray(self.normal) + self.offset
        return out

    @property
    def tilt_deg(self) -> float:
        """Angle between the plane's normal and the base frame's z axis."""
        return float(np.degrees(np.arccos(np.clip(self.normal[2], -1.0, 1.0))))

    def height_at(self, x: float, y: float) -> float:
        """The plane's z at (x, y) of the base frame."""
        a, b, c = self.normal
        return float(-(a * x + b * y + self.offset) / c)

    def to_dict(self) -> dict[str, object]:
        return {
            "normal": [round(v, 6) for v in self.normal],
            "offset_m": round(self.offset, 6),
            "tilt_deg": round(self.tilt_deg, 4),
            "inlier_fraction": round(self.inlier_fraction, 4),
            "rms_mm": round(self.rms_m * 1e3, 3),
        }


def _oriented(normal: np.ndarray, offset: float) -> tuple[np.ndarray, float]:
    n = float(np.linalg.norm(normal))
    normal, offset = normal / n, offset / n
    return (-normal, -offset) if normal[2] < 0 else (normal, offset)


def _finish(points: np.ndarray, normal: np.ndarray, offset: float, cfg: CloudConfig) -> Plane:
    """Least-squares refit on the inliers of a hypothesis, then its inlier share and spread."""
    inl = np.abs(points @ normal + offset) <= cfg.plane_threshold_m
    if np.count_nonzero(inl) >= 3:
        q = points[inl]
        c = q.mean(axis=0)
        scatter = q.T @ q / len(q) - np.outer(c, c)  # 3 x 3: its least eigenvector is the plane's normal
        _, vecs = np.linalg.eigh(scatter)
        normal, offset = _oriented(vecs[:, 0], float(-vecs[:, 0] @ c))
    dist = points @ normal + offset
    inl = np.abs(dist) <= cfg.plane_threshold_m
    rms = float(np.sqrt(np.mean(dist[inl] ** 2))) if inl.any() else float("nan")
    return Plane(tuple(float(v) for v in normal), float(offset), float(inl.mean()), rms)  # type: ignore[arg-type]


def _numpy_hypothesis(points: np.ndarray, cfg: CloudConfig) -> tuple[np.ndarray, float]:
    """Every hypothesis at once: normals of random triples, each scored on the same random subset."""
    rng = np.random.default_rng(cfg.seed)
    n = len(points)
    score = points[rng.choice(n, size=min(cfg.plane_score_points, n), replace=False)]
    tri = points[rng.integers(0, n, size=(cfg.plane_iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not ok.any():
        raise ValueError("the points are collinear: no plane through them")
    normals = normals[ok] / norms[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    inliers = np.count_nonzero(np.abs(score @ normals.T + offsets) <= cfg.plane_threshold_m, axis=0)
    best = int(np.argmax(inliers))
    return normals[best], float(offsets[best])


def _open3d_hypothesis(points: np.ndarray, cfg: CloudConfig) -> tuple[np.ndarray, float]:
    o3d = open3d()
    o3d.utility.random.seed(cfg.seed)
    model, _ = o3d_cloud(points).segment_plane(cfg.plane_threshold_m, 3, cfg.plane_iterations)  # type: ignore[attr-defined]
    return np.asarray(model[:3], dtype=np.float64), float(model[3])


def fit_plane(points: np.ndarray, cfg: CloudConfig = CloudConfig()) -> Plane:
    """The dominant plane of an N x 3 cloud (or an organized H x W x 3 one; all-zero points are skipped)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.any(p != 0.0, axis=1)]
    if len(p) < 3:
        raise ValueError(f"a plane needs at least 3 points, the cloud has {len(p)}")
    if cfg.plane_engine is Engine.OPEN3D:
        normal, offset = _open3d_hypothesis(p, cfg)
    else:
        normal, offset = _numpy_hypothesis(p, cfg)
    normal, offset = _oriented(normal, offset)
    return _finish(p, normal, offset, cfg)
