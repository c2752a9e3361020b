"""Typed robot faults. Each carries what an operator needs to act on it; any that ends a trial is failure mode F."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class RobotFault(Exception):
    """Base of every robot fault; the paper's failure mode F when it ends a trial."""

    failure_mode = "F"


@dataclass
class Unreachable(RobotFault):
    """No inverse-kinematics solution for a target: outside the arm's reachable workspace."""

    arm: str
    target: tuple[float, ...]
    reason: str

    def __str__(self) -> str:
        xyz = ", ".join(f"{v:.3f}" for v in self.target[:3])
        return f"{self.arm} arm cannot reach ({xyz}) m: {self.reason}"


@dataclass
class NearSingularity(Unreachable):
    """A solution exists but is too close to a singular configuration to execute safely."""

    sigma_min: float = 0.0

    def __str__(self) -> str:
        return f"{super().__str__()} (smallest Jacobian singular value {self.sigma_min:.3f})"


@dataclass
class JointLimit(Unreachable):
    """The only solutions put a joint within the safety margin of its limit."""

    joint: str = ""
    value_rad: float = float(np.nan)

    def __str__(self) -> str:
        return f"{super().__str__()} ({self.joint} at {np.degrees(self.value_rad):.1f}°)"


class ForceLimit(RobotFault):
    """The cable's load on a gripper exceeded the configured limit."""


class ControllerError(RobotFault):
    """The robot controller reported an error: its event-log code (or RWS status code) and title."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class MotionSupervision(ControllerError):
    """The controller's motion supervision stopped the arm: an unexpected load, as in a collision."""


class Disconnected(RobotFault):
    """The connection to the controller or camera was lost."""


class CommunicationTimeout(Disconnected):
    """A call to the controller or camera got no answer in time."""

    def __init__(self, operation: str, timeout_s: float) -> None:
        super().__init__(f"{operation}: no answer within {timeout_s:g} s")
        self.operation = operation
        self.timeout_s = timeout_s


class SafetyStop(RobotFault):
    """Emergency stop, guard stop or motors off."""


class CameraFault(RobotFault):
    """The camera could not deliver a frame (scene not static, timeout, disconnected)."""
