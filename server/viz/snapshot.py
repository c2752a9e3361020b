"""Scene updates for the 3-D view, built next to the trial from its events and the frames they carry.

NumPy only (no viser): it runs in the trial's worker process and sends small messages (a downsampled cloud per
capture, detections lifted to 3-D, gripper poses and modes, the simulator's cable polyline) to the service,
which draws them (``server.viz.live``).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.core import Observation, RobotState
from server.pointcloud import CloudConfig, voxel_downsample

SceneUpdate = dict[str, Any]
log = logging.getLogger("sgtm.viz")


@dataclass(frozen=True)
class FeedConfig:
    # The design's budget is <= 100-200 k; 20 k keeps an update < 0.3 MB and a long trial's recording some 10 MB
    max_cloud_points: int = 20_000
    cable_stride: int = 2  # every n-th simulated cable vertex (a 2.3 m rod at ~1 cm spacing)
    lift_search_px: int = 6  # a detection on a pixel without depth takes the nearest valid pixel this close
    raised_m: float = 0.003  # points this far above the table (z = 0) are drawn in the cable colour
    # One point per 8 mm cube, so the cable dangling near the camera is not drawn denser than the table: ~17 k
    # points for a 1032 x 772 frame. NumPy, not open3d: open3d is faster per cloud (docs/pointcloud.md) but its
    # import costs every trial worker ~1 s and 220 MB for one cloud every few seconds.
    voxel_m: float | None = 0.008


CABLE_RGB = np.array([255, 140, 20], dtype=np.float32)


def downsample_cloud(
    obs: Observation, max_points: int, raised_m: float = 0.003, voxel_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Valid points of a capture (N x 3 float32) with colours (N x 3 uint8): the intensity, lifted so the dark
    table stays visible, and points above the table tinted like the cable. One point per ``voxel_m`` cube when
    given, else a regular pixel grid; then every k-th point, so at most ``max_points``."""
    valid = int(np.count_nonzero(obs.depth > 0))
    stride = 1 if voxel_m else max(1, int(np.ceil(np.sqrt(valid / max(max_points, 1)))))
    depth = obs.depth[::stride, ::stride]
    keep = depth > 0
    pts = obs.points[::stride, ::stride][keep].astype(np.float32)
    g = obs.intensity[::stride, ::stride][keep].astype(np.float32)
    rgb = np.repeat((70.0 + 0.7 * g)[:, None], 3, axis=1)
    raised = pts[:, 2] > raised_m
    rgb[raised] = 0.35 * rgb[raised] + 0.65 * CABLE_RGB
    colors = np.clip(rgb, 0, 255).astype(np.uint8)
    if voxel_m:
        pts, voxel_colors = voxel_downsample(pts, colors, CloudConfig(voxel_m=voxel_m))
        assert voxel_colors is not None
        colors = voxel_colors
    if len(pts) > max_points:
        step = int(np.ceil(len(pts) / max_points))
        pts, colors = pts[::step], colors[::step]
    return pts, colors


def lift(obs: Observation, px: Any, search_px: int) -> list[float] | None:
    """The base-frame point under pixel ``px`` (u, v), or the nearest one with depth; None if there is none."""
    h, w = obs.depth.shape
    u, v = round(float(px[0])), round(float(px[1]))
    if not (0 <= u < w and 0 <= v < h):
        return None
    if obs.depth[v, u] > 0:
        return [round(float(x), 4) for x in obs.points[v, u]]
    v0, v1, u0, u1 = max(v - search_px, 0), min(v + search_px + 1, h), max(u - search_px, 0), min(u + search_px + 1, w)
    vs, us = np.nonzero(obs.depth[v0:v1, u0:u1] > 0)
    if len(vs) == 0:
        return None
    k = int(np.argmin((vs + v0 - v) ** 2 + (us + u0 - u) ** 2))
    return [round(float(x), 4) for x in obs.points[vs[k] + v0, us[k] + u0]]


def _box_points(obs: Observation, box: Any) -> np.ndarray:
    u0, v0, u1, v1 = (round(float(x)) for x in box)
    h, w = obs.depth.shape
    u0, u1, v0, v1 = max(u0, 0), min(u1, w), max(v0, 0), min(v1, h)
    if u1 <= u0 or v1 <= v0:
        return np.zeros((0, 3), np.float32)
    d = obs.depth[v0:v1, u0:u1]
    return obs.points[v0:v1, u0:u1][d > 0]


class SceneFeed:
    """Turns each event of a trial (as the JSON dict it is stored as) into one scene update. Keeps the last
    capture, so detections (logged in pixels) can be placed in 3-D. The array work runs on a thread."""

    def __init__(self, cfg: FeedConfig = FeedConfig()) -> None:
        self.cfg = cfg
        self._obs: dict[int, Observation] = {}
        self.failures = 0

    async def send(
        self,
        event: dict,
        obs: Observation | None,
        state: RobotState,
        cable: np.ndarray | None,
        to: Callable[[SceneUpdate], None],
    ) -> None:
        """Build the update and hand it on; a failure is logged and never reaches the trial (the 3-D view is a
        convenience: a trial must not stop or count a fault because of it)."""
        try:
            to(await self.update(event, obs, state, cable))
        except Exception:
            self.failures += 1
            if self.failures == 1:
                log.exception("3-D view update failed on %s; the trial goes on", event.get("type"))

    async def update(
        self, event: dict, obs: Observation | None, state: RobotState, cable: np.ndarray | None = None
    ) -> SceneUpdate:
        """One update: the event's detections, crop or primitive, the grippers of ``state`` and, on the
        simulator, the ``cable`` polyline."""
        kind = event.get("type", "")
        up: SceneUpdate = {"t": float(event.get("t", 0.0)), "type": kind}
        if obs is not None:
            self._obs = {obs.frame_id: obs}  # detections refer to the capture just before them
            up["cloud"] = await asyncio.to_thread(
                downsample_cloud, obs, self.cfg.max_cloud_points, self.cfg.raised_m, self.cfg.voxel_m
            )
        last = self._obs.get(int(event.get("frame_id", -1)))
        if kind == "perceived" and last is not None:
            up["detections"] = await asyncio.to_thread(self._detections, event, last)
        if kind == "stop_checked":
            up["crop"] = {
                "corners_m": event.get("crop", {}).get("corners_m", []),
                "decision": event.get("result", {}).get("decision", ""),
            }
        if kind in ("action_started", "action_finished"):
            up["primitive"] = event.get("primitive") if kind == "action_started" else None
        up["grippers"] = {
            arm.value: {
                "position": list(state.poses[arm].position),
                "wxyz": list(state.poses[arm].wxyz),
                "grip": state.grips[arm].value,
                "holding": bool(state.holding.get(arm, False)),
            }
            for arm in state.poses
        }
        if cable is not None:
            up["cable"] = np.asarray(cable, dtype=np.float32)[:: self.cfg.cable_stride]
        return up

    def _detections(self, d: dict, obs: Observation) -> dict:
        s = self.cfg.lift_search_px
        ends = [p for e in d.get("endpoints", []) if (p := lift(obs, e["px"], s)) is not None]
        knots = []
        for k in d.get("knots", []):
            pts = _box_points(obs, k["box"])
            if len(pts) == 0:
                continue
            lo, hi = np.percentile(pts, 5, axis=0), np.percentile(pts, 95, axis=0)
            pulls = [p for q in k.get("pull_points", [])[:2] if (p := lift(obs, q, s)) is not None]
            knots.append(
                {
                    "center": ((lo + hi) / 2).round(4).tolist(),
                    "size": np.maximum(hi - lo, 0.01).round(4).tolist(),
                    "class": k.get("class", "knot"),
                    "score": float(k.get("score", 0.0)),
                    "pull_points": pulls,
                }
            )
        traces = []
        for tr in d.get("traces", []):
            line = [p for q in tr.get("path", []) if (p := lift(obs, q, s)) is not None]
            if len(line) >= 2:
                traces.append(line)
        return {"endpoints": ends, "knots": knots, "traces": traces}
