"""A trial's record on disk: ``events.jsonl`` (one event per line, flushed as it happens) and its frames."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import cv2
import numpy as np

from server.core import Observation
from server.sgtm.events import TrialEvent


def depth_png(depth: np.ndarray) -> np.ndarray:
    """Depth (m) as 16-bit tenths of a millimetre, 0 invalid: lossless at the sensor's 0.1 mm step."""
    return np.clip(np.round(depth * 10000.0), 0, 65535).astype(np.uint16)


class TrialRecorder:
    """Event sink writing ``events.jsonl`` plus ``frames/NNNNN_gray.png`` and ``_depth.png`` per capture."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        (self.out / "frames").mkdir(parents=True, exist_ok=True)
        self._events = open(self.out / "events.jsonl", "a", encoding="utf-8")  # noqa: SIM115 - held open
        self._camera_written = False

    def _write_frame(self, obs: Observation) -> None:
        stem = self.out / "frames" / f"{obs.frame_id:05d}"
        cv2.imwrite(f"{stem}_gray.png", obs.intensity)
        cv2.imwrite(f"{stem}_depth.png", depth_png(obs.depth))
        if not self._camera_written:
            k = obs.intrinsics
            cam = {
                "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height},
                "T_base_camera": np.asarray(obs.T_base_camera).tolist(),
                "depth_png_scale_m": 1e-4,
            }
            (self.out / "camera.json").write_text(json.dumps(cam, indent=1))
            self._camera_written = True

    async def __call__(self, event: TrialEvent, obs: Observation | None) -> None:
        if obs is not None:
            await asyncio.to_thread(self._write_frame, obs)
        self._events.write(event.model_dump_json() + "\n")
        self._events.flush()

    def close(self) -> None:
        self._events.close()
