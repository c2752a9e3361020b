"""One overhead RGBD capture as a depth camera delivers it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.core.camera import Intrinsics


@dataclass(frozen=True)
class Observation:
    """Depth 0 marks invalid pixels; points are in the base frame (zeros where invalid)."""

    depth: np.ndarray  # H x W float32 m
    intensity: np.ndarray  # H x W uint8
    points: np.ndarray  # H x W x 3 float32
    intrinsics: Intrinsics
    T_base_camera: np.ndarray  # 4 x 4
    stamp: float  # robot clock (s) when the exposure ended
    frame_id: int = 0
