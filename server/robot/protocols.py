"""The async interfaces the SGTM primitives drive. The simulator adapters and the YuMi / PhoXi drivers implement
them, so a trial is the same code on both; every call awaits completion or raises a ``RobotFault``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from server.core import Arm, Grip, MotionResult, Observation, Pose, RobotState


@runtime_checkable
class BimanualRobot(Protocol):
    #: True when time passes on its own (hardware); False when the robot's clock only advances with its calls.
    realtime: bool

    async def home(self) -> MotionResult: ...

    async def move(
        self, targets: Mapping[Arm, Pose | Sequence[Pose]], speed: float | None = None, force_limit: float | None = None
    ) -> MotionResult:
        """Synchronised Cartesian motion of the given arms through their waypoints. With ``force_limit`` (N) the
        motion ends early, holding, once the load on a gripper exceeds it (``stopped_by_force``)."""
        ...

    async def set_grip(self, arm: Arm, grip: Grip) -> None: ...

    async def rotate_wrist(
        self, arm: Arm, amplitude_rad: float, cycles: int, frequency_hz: float, radius_m: float = 0.0
    ) -> MotionResult:
        """Oscillate the wrist ±amplitude for ``cycles`` periods; the TCP swings on ``radius_m`` about the wrist
        axis. The frequency is lowered where the wrist's velocity limit requires (``detail['frequency_hz']``)."""
        ...

    async def wait(self, seconds: float) -> None:
        """Hold still for ``seconds`` (the cable settles)."""
        ...

    def add_idle_time(self, seconds: float) -> None:
        """Non-realtime robots only: count ``seconds`` of standing still (perception compute) on the clock."""
        ...

    def can_reach(self, arm: Arm, pose: Pose, path_from: Pose | None = None) -> bool:
        """Whether the arm can reach the pose, along a straight path from ``path_from`` if given (kinematics
        only; no motion)."""
        ...

    async def state(self) -> RobotState: ...

    async def stop(self) -> None:
        """Safe stop: halt every motion and hold. Idempotent."""
        ...

    async def reset(self) -> None:
        """Clear faults, open the jaws and go home."""
        ...


@runtime_checkable
class DepthCamera(Protocol):
    async def capture(self) -> Observation:
        """One depth + intensity frame. Structured light needs a static scene: raises ``CameraFault`` while the
        robot moves."""
        ...


@runtime_checkable
class GroundTruthSource(Protocol):
    """The simulator's side channel for scoring and the oracle backend; never read by the policy."""

    def snapshot(self) -> dict[str, Any]:
        """Knot topology and workspace facts of the cable now (the ``GroundTruth`` event's payload)."""
        ...

    def labels(self, obs: Observation) -> dict[str, Any]:
        """The ``labels.json`` ground truth of a capture."""
        ...

    def cable_points(self) -> np.ndarray: ...
