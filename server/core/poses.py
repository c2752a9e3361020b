"""Tool poses in the robot base frame (SI units; x forward, y left, z up, origin on the table under the robot).

The grippers approach from above, so a pose is a tool position plus a wrist angle (yaw) about the vertical
approach axis; ``wxyz`` is the same orientation as a quaternion for drivers that want one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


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

    def to_dict(self) -> dict[str, Any]:
        return {"position": [round(v, 5) for v in self.position], "yaw": round(self.yaw, 4)}
