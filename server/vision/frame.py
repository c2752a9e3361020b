"""A camera frame as perception sees it: depth, intensity, organized cloud and the camera that took it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.core import CameraModel


@dataclass(frozen=True)
class Frame:
    """One overhead capture. Depth 0 marks invalid pixels; so do all-zero points."""

    depth: np.ndarray  # H x W float32 metres
    gray: np.ndarray  # H x W uint8
    points: np.ndarray  # H x W x 3 float32, robot base frame
    camera: CameraModel
    # Simulator ground truth (the labels.json schema) when the frame is simulated. Only the oracle backend and
    # scoring read it, never the policy.
    truth: dict | None = None

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.gray.shape
        return h, w

    @property
    def valid(self) -> np.ndarray:
        return self.depth > 0
