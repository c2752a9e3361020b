"""The perception interface every backend implements: detections, visual tracing and the stop condition."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from server.vision import stop_condition, tracing
from server.vision.endpoints import EndpointConfig
from server.vision.frame import Frame
from server.vision.knots import KnotConfig
from server.vision.percept import Keypoint, Percept, StopResult, TraceResult
from server.vision.segmentation import SegmentationConfig, segment
from server.vision.stop_condition import StopConditionConfig
from server.vision.tracing import VisualTracingConfig


@dataclass(frozen=True)
class PerceptionConfig:
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    endpoints: EndpointConfig = field(default_factory=EndpointConfig)
    knots: KnotConfig = field(default_factory=KnotConfig)
    tracing: VisualTracingConfig = field(default_factory=VisualTracingConfig)
    stop: StopConditionConfig = field(default_factory=StopConditionConfig)


class PerceptionBackend(ABC):
    """One perception backend. Detection differs per backend; tracing and the stop condition are the paper's
    analytic methods on top of the backend's segmentation and endpoint detector."""

    name: ClassVar[str]
    #: Whether the backend reads the simulator's labels with each frame (the oracle); such a backend runs only
    #: where a ground-truth side channel exists.
    needs_ground_truth: ClassVar[bool] = False

    def __init__(self, cfg: PerceptionConfig | None = None) -> None:
        self.cfg = cfg or PerceptionConfig()

    @abstractmethod
    def perceive(self, frame: Frame) -> Percept:
        """Endpoints and knots in the frame."""

    def endpoints(self, frame: Frame) -> list[Keypoint]:
        return self.perceive(frame).endpoints

    def mask(self, frame: Frame) -> np.ndarray:
        return segment(frame.gray, self.cfg.segmentation)

    def trace(self, frame: Frame, endpoint_px: tuple[float, float]) -> TraceResult:
        """Visual tracing from an endpoint to the first crossing (paper §IV-C)."""
        return tracing.trace(self.mask(frame), endpoint_px, self.cfg.tracing)

    def stop_condition(
        self,
        frame: Frame,
        gripper: np.ndarray,
        front: np.ndarray,
        remaining_m: float,
        endpoints: Sequence[Keypoint] | None = None,
    ) -> StopResult:
        """ENDPOINT, KNOT or STRAIGHT for the cable ahead of the sliding gripper (paper §IV-C)."""
        eps = self.endpoints(frame) if endpoints is None else endpoints
        return stop_condition.evaluate(frame, gripper, front, remaining_m, eps, self.cfg.stop)
