"""``sgtm bench pointcloud``: the NumPy and open3d engines side by side on simulated 1032 x 772 frames, for
speed and for agreement: the table plane, flying-pixel removal (on a frame with flying pixels added), voxel
downsampling and the stop condition's crop."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from typing import Any

import numpy as np

from server.bench.perception import to_frame
from server.pointcloud import CloudConfig, Engine, fit_plane, outlier_mask, voxel_downsample
from server.pointcloud.config import o3d_cloud, open3d
from server.sim import start_cache, tracing_views
from server.sim.render import Renderer
from server.vision.stop_condition import StopConditionConfig, crop_corners, crop_mask

Progress = Callable[[str], None]


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median milliseconds over ``repeats`` calls after one warm-up call, and the last result."""
    out = fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return round(statistics.median(ts), 2), out


def add_flying_pixels(points: np.ndarray, valid: np.ndarray, camera_origin: np.ndarray, n: int, seed: int):
    """A copy of the cloud with ``n`` valid pixels moved 2-20 cm along their camera ray toward the camera, as a
    structured-light scanner's mixed pixels at depth edges are; returns it and the mask of the moved pixels."""
    rng = np.random.default_rng(seed)
    idx = rng.choice(np.flatnonzero(valid), size=n, replace=False)
    p = points.copy().reshape(-1, 3)
    ray = camera_origin - p[idx]
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    p[idx] += ray * rng.uniform(0.02, 0.20, size=(n, 1))
    moved = np.zeros(valid.size, dtype=bool)
    moved[idx] = True
    return p.reshape(points.shape), moved.reshape(valid.shape)


def _o3d_crop_count(points: np.ndarray, valid: np.ndarray, corners: np.ndarray) -> int:
    o3d = open3d()
    box = o3d.geometry.OrientedBoundingBox.create_from_points(o3d.utility.Vector3dVector(corners))
    return len(box.get_point_indices_within_bounding_box(o3d_cloud(points[valid]).points))  # type: ignore[attr-defined]


def run(repeats: int = 5, seed: int = 0, flying: int = 2000, progress: Progress | None = None) -> dict:
    """Time each operation with each engine on a tier-1 scene (``seed``) and a tracing view; returns the figures."""
    if repeats < 1 or flying < 0:
        raise ValueError("--repeats must be at least 1 and --flying at least 0")
    say = progress or (lambda _msg: None)
    renderer = Renderer()
    say("tier-1 scene")
    capture = renderer.render_world(start_cache.generate(1, seed, cache=start_cache.StartStateCache.from_env()).world)
    pts, valid = capture.points, capture.depth > 0
    origin = capture.camera.T_base_camera[:3, 3]
    noisy, moved = add_flying_pixels(pts, valid, origin, flying, seed)
    t0 = time.perf_counter()
    open3d()
    import_s = round(time.perf_counter() - t0, 2)
    out: dict[str, Any] = {
        "frame": list(valid.shape[::-1]),
        "valid_points": int(np.count_nonzero(valid)),
        "flying_pixels": flying,
        "repeats": repeats,
        "open3d_import_s": import_s,
        "engines": {},
    }
    for engine in Engine:
        say(f"{engine.value}: plane, outliers, voxels")
        cfg = CloudConfig(plane_engine=engine, outlier_engine=engine, voxel_engine=engine)
        flat, stream = pts[valid], replace(cfg, voxel_m=0.008)
        ms_plane, plane = _timed(partial(fit_plane, pts, cfg), repeats)
        ms_out, mask = _timed(partial(outlier_mask, noisy, valid, cfg), repeats)
        clean = outlier_mask(pts, valid, cfg)
        ms_vox, (down, _) = _timed(partial(voxel_downsample, flat, None, cfg), repeats)
        ms_stream, (sdown, _) = _timed(partial(voxel_downsample, flat, None, stream), repeats)
        out["engines"][engine.value] = {
            "plane": {"ms": ms_plane} | plane.to_dict(),
            "outliers": {
                "ms": ms_out,
                "flagged": int(np.count_nonzero(mask)),
                "flying_recall": round(float(np.count_nonzero(mask & moved)) / max(flying, 1), 4),
                "good_points_flagged": int(np.count_nonzero(mask & ~moved)),
                "clean_frame_flagged": int(np.count_nonzero(clean)),
            },
            "voxels_4mm": {"ms": ms_vox, "points": len(down)},
            "voxels_8mm": {"ms": ms_stream, "points": len(sdown)},
        }
    say("tracing view: the stop condition's crop")
    view = tracing_views.build("knot", seed)
    frame = to_frame(renderer.render_world(view.world))
    sc = StopConditionConfig()
    ms_np, (mask, _) = _timed(lambda: crop_mask(frame, view.gripper, view.front, sc), repeats)
    corners = crop_corners(view.gripper, view.front, sc)
    ms_o3d, n_o3d = _timed(lambda: _o3d_crop_count(frame.points, frame.valid, corners), repeats)
    out["crop"] = {
        "numpy": {"ms": ms_np, "points": int(np.count_nonzero(mask))},
        "open3d": {"ms": ms_o3d, "points": n_o3d},
    }
    return out


def describe(fig: dict) -> list[str]:
    e = fig["engines"]
    lines = [
        f"{fig['frame'][0]} x {fig['frame'][1]} frame, {fig['valid_points']} valid points, {fig['repeats']} repeats "
        f"(median ms); open3d import {fig['open3d_import_s']} s",
        f"{'operation':28s} {'numpy':>10s} {'open3d':>10s}",
    ]
    for key, label in (
        ("plane", "table plane (RANSAC)"),
        ("outliers", "outlier removal"),
        ("voxels_4mm", "voxel downsample 4 mm"),
        ("voxels_8mm", "voxel downsample 8 mm"),
    ):
        lines.append(f"{label:28s} {e['numpy'][key]['ms']:>10.1f} {e['open3d'][key]['ms']:>10.1f}")
    c = fig["crop"]
    lines.append(f"{'stop-condition crop':28s} {c['numpy']['ms']:>10.1f} {c['open3d']['ms']:>10.1f}")
    for name in ("numpy", "open3d"):
        p, o = e[name]["plane"], e[name]["outliers"]
        lines.append(
            f"{name}: plane tilt {p['tilt_deg']} deg, offset {p['offset_m'] * 1e3:.2f} mm, inliers "
            f"{p['inlier_fraction']:.3f}; outliers: {o['flying_recall']:.1%} of {fig['flying_pixels']} flying "
            f"pixels found, {o['good_points_flagged']} good points flagged ({o['clean_frame_flagged']} on the "
            f"frame without them); crop {c[name]['points']} points"
        )
    return lines
