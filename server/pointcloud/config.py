"""The engines and the tunables of the point-cloud work, with the engine each operation defaults to."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from types import ModuleType

import numpy as np


class Engine(StrEnum):
    NUMPY = "numpy"
    OPEN3D = "open3d"


@dataclass(frozen=True)
class CloudConfig:
    # Defaults: the faster engine per operation on a 1032 x 772 frame (docs/pointcloud.md, `sgtm bench pointcloud`)
    plane_engine: Engine = Engine.NUMPY
    outlier_engine: Engine = Engine.NUMPY
    voxel_engine: Engine = Engine.NUMPY
    # Table plane (RANSAC): inlier band, hypotheses, and the points each NumPy hypothesis is scored on
    plane_threshold_m: float = 0.003
    plane_iterations: int = 100
    plane_score_points: int = 20_000
    # Statistical outlier removal: a point is an outlier if the mean distance to its neighbours exceeds the
    # frame's mean of that statistic by this many standard deviations. open3d takes the 3-D k nearest; the NumPy
    # engine the nearest ``grid_neighbours`` within a (2r + 1)^2 pixel window of the organized frame, so a point on
    # the rim of a thin cable still finds neighbours on the cable rather than on the table far below it.
    outlier_neighbours: int = 20
    outlier_std_ratio: float = 2.0
    grid_radius_px: int = 1
    grid_neighbours: int = 4
    outlier_floor: float = 1.5  # NumPy engine: never flag a point closer to its neighbours than 1.5 x the median
    voxel_m: float = 0.004  # the 3-D view's grid: a 5 mm cable stays about one voxel wide
    seed: int = 0

    def __post_init__(self) -> None:
        if self.plane_threshold_m <= 0 or self.voxel_m <= 0 or self.outlier_std_ratio <= 0:
            raise ValueError("plane_threshold_m, voxel_m and outlier_std_ratio must be positive")
        if not 0 < self.grid_neighbours <= (2 * self.grid_radius_px + 1) ** 2 - 1:
            raise ValueError("grid_neighbours must be between 1 and the window's pixel count less one")
        if self.plane_iterations < 1 or self.plane_score_points < 3 or self.outlier_neighbours < 1:
            raise ValueError("plane_iterations, plane_score_points and outlier_neighbours must be positive")


def open3d() -> ModuleType:
    """open3d, imported on first use (it takes about a second and 200 MB): a clear error if it is missing."""
    try:
        import open3d as o3d
    except ImportError as e:  # pragma: no cover - the default install has it
        raise RuntimeError(f"the open3d engine needs open3d==0.20.0 (and the system library libusb-1.0-0): {e}") from e
    return o3d


def o3d_cloud(points: np.ndarray) -> object:
    """An N x 3 array as an open3d point cloud (open3d stores float64)."""
    o3d = open3d()
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))
