"""What a PhoXi backend delivers, and the calls the camera adapter makes on it (all blocking, one thread)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class RawFrame:
    """One frame as the device sends it: millimetres, camera frame, 0 where invalid."""

    intensity: np.ndarray  # H x W float32, the projector/LED texture, not normalised
    xyz_mm: np.ndarray | None  # H x W x 3 float32 (CalibratedABC_Grid), or None
    depth_mm: np.ndarray | None  # H x W float32, or None when xyz is given
    frame_id: int
    timestamp_s: float
    confidence: np.ndarray | None = None  # H x W uint8, 0 = invalid

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.intensity.shape[:2]
        return int(h), int(w)


class BackendTimeout(Exception):
    """No frame arrived within the fetch timeout."""


@runtime_checkable
class PhoXiBackend(Protocol):
    def connect(self) -> None: ...

    def configure(self) -> None:
        """Software trigger; the components the adapter needs enabled."""
        ...

    def trigger(self) -> int:
        """Start one exposure; returns the frame id it will carry."""
        ...

    def fetch(self, timeout_s: float) -> RawFrame:
        """The next delivered frame (possibly an older, late one), or ``BackendTimeout``."""
        ...

    def close(self) -> None: ...
