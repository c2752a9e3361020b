"""Dependency-free value types every layer shares: arms and grips, poses, cameras, observations, motion results
and the scene vocabulary with the trial spec. Only the standard library and numpy; never MuJoCo."""

from server.core.arms import Arm, Grip
from server.core.camera import CameraModel, Intrinsics
from server.core.motion import MotionResult, RobotState
from server.core.observation import Observation
from server.core.poses import Pose
from server.core.scene import (
    SCENE_FIELDS,
    TIERS,
    Knot,
    KnotSpec,
    Position,
    SceneSpec,
    Separation,
    Tightness,
    TrialSpec,
    sample_spec,
)

__all__ = [
    "SCENE_FIELDS",
    "TIERS",
    "Arm",
    "CameraModel",
    "Grip",
    "Intrinsics",
    "Knot",
    "KnotSpec",
    "MotionResult",
    "Observation",
    "Pose",
    "Position",
    "RobotState",
    "SceneSpec",
    "Separation",
    "Tightness",
    "TrialSpec",
    "sample_spec",
]
