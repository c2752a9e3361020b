"""Point-cloud work on the overhead camera's organized clouds: the table plane, flying-pixel removal and voxel
downsampling, each with a NumPy and an open3d engine (``docs/pointcloud.md`` has the measurements that chose the
defaults). Knows only core; open3d is imported only when an open3d engine is asked for."""

from server.pointcloud.config import CloudConfig, Engine
from server.pointcloud.filters import outlier_mask, voxel_downsample
from server.pointcloud.plane import Plane, fit_plane

__all__ = ["CloudConfig", "Engine", "Plane", "fit_plane", "outlier_mask", "voxel_downsample"]
