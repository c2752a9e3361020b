"""Writing a start state to disk: ``cable.npy`` (N x 3 vertex positions, metres, float64) and ``scene.json``."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np

from server.sim.tiers import StartState


def write_scene(out: Path, state: StartState) -> None:
    """Write the scene atomically (temp file + rename) so a crash never leaves a half-written file."""
    out.mkdir(parents=True, exist_ok=True)
    cable = np.ascontiguousarray(state.points, dtype=np.float64)
    tmp = out / ".cable.npy.tmp"
    with open(tmp, "wb") as f:
        np.save(f, cable)
    os.replace(tmp, out / "cable.npy")
    scene = state.summary()
    scene["cable_config"] = asdict(state.world.cfg.cable)
    scene["table"] = asdict(state.world.cfg.table)
    tmpj = out / ".scene.json.tmp"
    tmpj.write_text(json.dumps(scene, indent=2))
    os.replace(tmpj, out / "scene.json")
