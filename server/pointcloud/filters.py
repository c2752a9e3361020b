"""Flying-pixel removal and voxel downsampling."""

from __future__ import annotations

import numpy as np

from server.pointcloud.config import CloudConfig, Engine, o3d_cloud, open3d

DENSE_GRID_CELLS = 1 << 23  # voxel grids up to this many cells (64 MB of counts) are counted without sorting


def _grid_statistic(points: np.ndarray, valid: np.ndarray, cfg: CloudConfig) -> np.ndarray:
    """Per pixel, the mean 3-D distance to its ``grid_neighbours`` nearest valid pixels in the window (inf if
    it has fewer than half as many)."""
    r, k = cfg.grid_radius_px, cfg.grid_neighbours
    h, w = valid.shape
    points = points.astype(np.float32, copy=False)
    p = np.pad(points, ((r, r), (r, r), (0, 0)))
    v = np.pad(valid, r)
    d = np.empty(((2 * r + 1) ** 2 - 1, h, w), np.float32)
    i = 0
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dy == 0 and dx == 0:
                continue
            q = p[r + dy : r + dy + h, r + dx : r + dx + w]
            d[i] = np.einsum("ijk,ijk->ij", points - q, points - q)  # squared: the root is taken once at the end
            d[i][~v[r + dy : r + dy + h, r + dx : r + dx + w]] = np.inf
            i += 1
    near = np.sqrt(np.partition(d, k - 1, axis=0)[:k])
    finite = np.isfinite(near)
    n = finite.sum(axis=0)
    # a pixel at the image's edge or beside a dropout has fewer neighbours: half of k is enough
    mean = np.where(finite, near, 0.0).sum(axis=0) / np.maximum(n, 1)
    return np.where(n >= (k + 1) // 2, mean, np.inf)


def outlier_mask(points: np.ndarray, valid: np.ndarray, cfg: CloudConfig = CloudConfig()) -> np.ndarray:
    """H x W mask of the statistical outliers (flying pixels, specks) among the valid pixels of an organized
    cloud; a valid pixel with too few valid neighbours is an outlier too."""
    if points.shape[:2] != valid.shape or points.ndim != 3 or points.shape[2] != 3:
        raise ValueError(f"points must be H x W x 3 and valid H x W, got {points.shape} and {valid.shape}")
    out = np.zeros(valid.shape, dtype=bool)
    n = int(np.count_nonzero(valid))
    if n == 0:
        return out
    if cfg.outlier_engine is Engine.OPEN3D:
        idx = np.flatnonzero(valid)
        _, kept = o3d_cloud(points.reshape(-1, 3)[idx]).remove_statistical_outlier(  # type: ignore[attr-defined]
            cfg.outlier_neighbours, cfg.outlier_std_ratio
        )
        flat = np.ones(n, dtype=bool)
        flat[np.asarray(kept, dtype=np.int64)] = False
        out.reshape(-1)[idx] = flat
        return out
    stat = _grid_statistic(points, valid, cfg)
    finite = valid & np.isfinite(stat)
    if not finite.any():
        return valid.copy()
    s = stat[finite].astype(np.float64)
    # On a clean frame the spread is tiny, and mean + k std alone would flag float noise: a point must also
    # lie ``outlier_floor`` times farther from its neighbours than the frame's median point does.
    limit = max(float(s.mean() + cfg.outlier_std_ratio * s.std()), cfg.outlier_floor * float(np.median(s)))
    flagged: np.ndarray = valid & ~(stat <= limit)
    return flagged


def voxel_downsample(
    points: np.ndarray, colors: np.ndarray | None = None, cfg: CloudConfig = CloudConfig()
) -> tuple[np.ndarray, np.ndarray | None]:
    """One point per occupied ``voxel_m`` cube: the centroid of its points (N x 3 float32), and the mean of
    their colours (N x 3 uint8) when given."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if colors is not None and len(colors) != len(p):
        raise ValueError(f"{len(colors)} colours for {len(p)} points")
    if len(p) == 0:
        return np.zeros((0, 3), np.float32), None if colors is None else np.zeros((0, 3), np.uint8)
    if cfg.voxel_engine is Engine.OPEN3D:
        o3d = open3d()
        pcd = o3d_cloud(p)
        if colors is not None:
            pcd.colors = o3d.utility.Vector3dVector(np.asarray(colors, dtype=np.float64) / 255.0)  # type: ignore[attr-defined]
        down = pcd.voxel_down_sample(cfg.voxel_m)  # type: ignore[attr-defined]
        c = None if colors is None else np.clip(np.asarray(down.colors) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return np.asarray(down.points, dtype=np.float32), c
    cell = np.floor(p / cfg.voxel_m).astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    key = (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]
    cells = int(np.prod(span))
    if cells <= DENSE_GRID_CELLS:
        # A grid this small is counted densely: no sort (np.unique's argsort is most of its time)
        occupied = np.bincount(key, minlength=cells)
        index = np.flatnonzero(occupied)
        remap = np.empty(cells, dtype=np.int64)
        remap[index] = np.arange(len(index))
        inverse, counts = remap[key], occupied[index]
    else:
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    m = len(counts)
    sums = np.stack([np.bincount(inverse, weights=p[:, j], minlength=m) for j in range(3)], axis=1)
    centroid = sums / counts[:, None]
    if colors is None:
        return centroid.astype(np.float32), None
    c = np.asarray(colors, dtype=np.float64)
    mean = np.stack([np.bincount(inverse, weights=c[:, j], minlength=m) for j in range(3)], axis=1) / counts[:, None]
    return centroid.astype(np.float32), np.clip(mean + 0.5, 0, 255).astype(np.uint8)
