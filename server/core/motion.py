"""What a robot motion did and what the robot is doing now, in the same terms on the simulator and on hardware."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from server.core.arms import Arm, Grip
from server.core.poses import Pose


@dataclass(frozen=True)
class MotionResult:
    """The outcome of one motion. ``stopped_by_force`` is the paper's torque-limit stop; ``stopped_arm`` names the
    arm that tripped it where the driver knows."""

    completed: bool
    stopped_by_force: bool
    duration_s: float
    final_poses: dict[Arm, Pose] = field(default_factory=dict)
    peak_force_n: dict[Arm, float] = field(default_factory=dict)
    detail: dict[str, Any] = field(default_factory=dict)  # e.g. the shake frequency actually used after clamping
    stopped_arm: Arm | None = None


@dataclass(frozen=True)
class RobotState:
    poses: dict[Arm, Pose]
    grips: dict[Arm, Grip]  # the commanded jaw mode
    holding: dict[Arm, bool]  # whether cable is inside the jaws (the gripper's width sensor on hardware)
    time_s: float  # robot clock: simulated time, or seconds since connect on hardware
    stationary: bool
