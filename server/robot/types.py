"""Value types the robot and camera protocols exchange: poses, grips, observations, motion results, state.

SI units in the robot base frame (x forward, y left, z up, origin on the table under the robot). The grippers
approach from above, so a pose is a tool position plus a wrist angle (yaw) about the vertical approach axis;
``wxyz`` is the same orientation as a quaternion for drivers that want one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from server.sim.camera import Intrinsics as CameraIntrinsics  # pinhole intrinsics of a delivered frame
from server.sim.grippers import Arm, Grip

__all__ = ["Arm", "CameraIntrinsics", "Grip", "MotionResult", "Observation", "Pose", "RobotState"]


@dataclass(frozen=True)
class Pose:
    """Tool-centre-point pose: position (m) and orientation as a unit quaternion (w, x, y, z)."""

    position: tuple[float, float, float]
    wxyz: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0)  # tool z pointing down, yaw 0

    @classmethod
    def top_down(cls, position: np.ndarray | tuple[float, float, float], yaw: float = 0.0) -> Pose:
        """Gripper pointing straight down, turned ``yaw`` radians about the vertical."""
        # q = Rz(yaw) * Rx(pi): tool z axis along -z.
        c, s = math.cos(yaw / 2), math.sin(yaw / 2)
        p = tuple(float(v) for v in np.asarray(position, dtype=float)[:3])
        return cls(p, (0.0, c, s, 0.0))  # type: ignore[arg-type]

    @classmethod
    def from_xyzyaw(cls, v: np.ndarray) -> Pose:
        return cls.top_down(v[:3], float(v[3]))

    @property
    def yaw(self) -> float:
        _, x, y, _ = self.wxyz
        return 2.0 * math.atan2(y, x)

    def as_xyzyaw(self) -> np.ndarray:
        return np.array([*self.position, self.yaw])

    def with_position(self, position: np.ndarray | tuple[float, float, float]) -> Pose:
        return Pose(tuple(float(v) for v in np.asarray(position)[:3]), self.wxyz)  # type: ignore[arg-type]

    def to_dict(self) -> dict:
        return {"position": [round(v, 5) for v in self.position], "yaw": round(self.yaw, 4)}


@dataclass(frozen=True)
class Observation:
    """One overhead RGBD capture. Depth 0 marks invalid pixels; points are in the base frame (zeros if invalid)."""

    depth: np.ndarray  # H x W float32 m
    intensity: np.ndarray  # H x W uint8
    points: np.ndarray  # H x W x 3 float32
    intrinsics: CameraIntrinsics
    T_base_camera: np.ndarray  # 4 x 4
    stamp: float  # robot clock (s) when the exposure ended
    frame_id: int = 0


@dataclass(frozen=True)
class MotionResult:
    completed: bool
    stopped_by_force: bool
    duration_s: float
    final_poses: dict[Arm, Pose]
    peak_force_n: dict[Arm, float] = field(default_factory=dict)
    detail: dict = field(default_factory=dict)  # e.g. the shake frequency actually used after clamping


@dataclass(frozen=True)
class RobotState:
    poses: dict[Arm, Pose]
    grips: dict[Arm, Grip]  # the commanded jaw mode
    holding: dict[Arm, bool]  # whether cable is inside the jaws (the gripper's width sensor on hardware)
    time_s: float  # robot clock: simulated time, or seconds since connect on hardware
    stationary: bool
