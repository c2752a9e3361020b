"""Writing a scene folder: the start state (``cable.npy``, ``scene.json``) and one camera frame with its labels.

Frame files: ``depth.npy`` (H x W float32 m, 0 = invalid), ``gray.png`` (8-bit), ``points.npy`` (H x W x 3
float32, base frame), ``camera.json`` (intrinsics, extrinsics, shape) and ``labels.json`` (ground truth).
Every file is written to a temporary name and renamed, so a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import IO

import numpy as np

from server.sim import png
from server.sim.render import Capture
from server.sim.tiers import StartState


def _atomic(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        write(f)
    os.replace(tmp, path)


def _json(path: Path, obj: object) -> None:
    _atomic(path, lambda f: f.write(json.dumps(obj, indent=2).encode()))


def write_scene(out: Path, state: StartState) -> None:
    """The start state: cable vertices (N x 3 float64 m) and its summary."""
    out.mkdir(parents=True, exist_ok=True)
    cable = np.ascontiguousarray(state.points, dtype=np.float64)
    _atomic(out / "cable.npy", lambda f: np.save(f, cable))
    scene = state.summary()
    scene["cable_config"] = asdict(state.world.cfg.cable)
    scene["table"] = asdict(state.world.cfg.table)
    _json(out / "scene.json", scene)


def write_frame(out: Path, capture: Capture, labels: dict | None = None) -> None:
    """One camera frame in the capture-folder layout that ``sgtm perceive`` reads (real captures use it too)."""
    out.mkdir(parents=True, exist_ok=True)
    _atomic(out / "depth.npy", lambda f: np.save(f, capture.depth))
    _atomic(out / "points.npy", lambda f: np.save(f, capture.points))
    _atomic(out / "gray.png", lambda f: f.write(png.encode_gray(capture.gray)))
    _json(out / "camera.json", capture.camera.to_dict())
    if labels is not None:
        _json(out / "labels.json", labels)
