"""The PhoXi as a ``DepthCamera``: a blocking backend on its own thread, frames converted to an ``Observation``.

Millimetres become metres with 0 for invalid pixels; the texture becomes gamma-corrected 8-bit gray; the
organized cloud is put in the robot base frame with the calibration's ``T_base_camera``, its flying pixels
marked invalid; the calibration's crop is applied. A frame that arrives after its capture timed out is
recognised by its id and discarded.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from server.core import Observation
from server.pointcloud import CloudConfig, outlier_mask
from server.robot.faults import CameraFault
from server.robot.phoxi.backend import BackendTimeout, PhoXiBackend, RawFrame
from server.robot.phoxi.calibration import CameraCalibration

T = TypeVar("T")


@dataclass(frozen=True)
class PhoXiConfig:
    fetch_timeout_s: float = 10.0  # a full-resolution structured-light scan takes 1-3 s
    gamma: float = 2.2
    intensity_percentile: float = 99.5  # the texture's white point (robust to specular glints)
    # Mixed pixels at depth edges that the confidence map let through become invalid (statistical outlier
    # removal on the organized cloud, ~0.1-0.2 s a frame on two cores; docs/pointcloud.md)
    remove_outliers: bool = True
    cloud: CloudConfig = field(default_factory=CloudConfig)


def to_observation(raw: RawFrame, cal: CameraCalibration, cfg: PhoXiConfig, stamp: float) -> Observation:
    """Convert one raw frame (full sensor or already cropped to the calibration's crop)."""
    k_full = cal.intrinsics
    k = cal.delivered_intrinsics()
    tex = raw.intensity.astype(np.float32)
    xyz = None if raw.xyz_mm is None else raw.xyz_mm.astype(np.float32) / 1000.0
    depth = None if raw.depth_mm is None else raw.depth_mm.astype(np.float32) / 1000.0
    conf = raw.confidence
    if cal.crop is not None and raw.shape == (k_full.height, k_full.width):
        u0, v0, w, h = cal.crop
        rows, cols = slice(v0, v0 + h), slice(u0, u0 + w)
        tex = tex[rows, cols]
        xyz = None if xyz is None else xyz[rows, cols]
        depth = None if depth is None else depth[rows, cols]
        conf = None if conf is None else conf[rows, cols]
    if tex.shape != (k.height, k.width):
        raise CameraFault(
            f"PhoXi frame is {tex.shape[1]} x {tex.shape[0]}, the calibration expects {k.width} x {k.height}"
        )
    if xyz is None:
        if depth is None:
            raise CameraFault("PhoXi frame holds neither a point cloud nor a depth map")
        v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float32)
        xyz = np.stack([(u - k.cx) * depth / k.fx, (v - k.cy) * depth / k.fy, depth], axis=-1)
    z = xyz[..., 2]
    valid = np.isfinite(xyz).all(axis=-1) & (z > 0)
    if conf is not None:
        if conf.shape != valid.shape:
            raise CameraFault(f"PhoXi confidence map is {conf.shape}, the frame {valid.shape}")
        valid &= conf > 0
    r, t = cal.T_base_camera[:3, :3], cal.T_base_camera[:3, 3]
    points = (np.where(valid[..., None], xyz, 0.0) @ r.T + t).astype(np.float32)
    if cfg.remove_outliers:
        valid &= ~outlier_mask(points, valid, cfg.cloud)
    points[~valid] = 0.0
    white = float(np.percentile(tex, cfg.intensity_percentile)) or 1.0
    gray = (np.clip(tex / white, 0.0, 1.0) ** (1.0 / cfg.gamma) * 255.0).astype(np.uint8)
    return Observation(
        depth=np.where(valid, z, 0.0).astype(np.float32),
        intensity=gray,
        points=points,
        intrinsics=k,
        T_base_camera=cal.T_base_camera.copy(),
        stamp=stamp,
        frame_id=raw.frame_id,
    )


class PhoXiCamera:
    """``DepthCamera`` over a ``PhoXiBackend``; every backend call runs on the camera's own thread."""

    def __init__(self, backend: PhoXiBackend, calibration: CameraCalibration, cfg: PhoXiConfig | None = None) -> None:
        self.backend = backend
        self.calibration = calibration
        self.cfg = cfg or PhoXiConfig()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="phoxi")
        self._t0 = time.monotonic()
        self.discarded_late = 0

    async def _run(self, fn: Callable[[], T]) -> T:
        return await asyncio.get_running_loop().run_in_executor(self._executor, fn)

    async def connect(self) -> None:
        try:
            await self._run(self.backend.connect)
            await self._run(self.backend.configure)
        except CameraFault:
            raise
        except Exception as e:  # a vendor SDK's own exception types
            raise CameraFault(f"PhoXi: cannot connect: {e}") from e
        self._t0 = time.monotonic()

    async def close(self) -> None:
        await self._run(self.backend.close)
        self._executor.shutdown(wait=True)

    def _capture(self) -> RawFrame:
        wanted = self.backend.trigger()
        deadline = time.monotonic() + self.cfg.fetch_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BackendTimeout()
            raw = self.backend.fetch(left)
            if raw.frame_id >= wanted:
                return raw
            self.discarded_late += 1  # the frame of an earlier, timed-out capture

    async def capture(self) -> Observation:
        try:
            raw = await asyncio.wait_for(self._run(self._capture), self.cfg.fetch_timeout_s + 5.0)
        except (BackendTimeout, TimeoutError) as e:
            raise CameraFault(f"PhoXi: no frame within {self.cfg.fetch_timeout_s:g} s") from e
        except CameraFault:
            raise
        except Exception as e:
            raise CameraFault(f"PhoXi: capture failed: {e}") from e
        stamp = time.monotonic() - self._t0
        return await asyncio.to_thread(to_observation, raw, self.calibration, self.cfg, stamp)
