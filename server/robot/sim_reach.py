"""YuMi reachability for the simulated robot: every gripper motion passes the same kinematic gate as hardware.

The simulated grippers are free bodies, so on their own they could go anywhere. ``ReachGate`` checks each
target, and waypoints along the straight path to it, against both arms' kinematics, so a move that the real
YuMi could not make raises a typed fault (failure mode F) and the gripper does not move.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from server.robot.faults import Unreachable
from server.robot.yumi.kinematics import KinematicsConfig, YumiKinematics
from server.sim.grippers import Arm
from server.sim.world import MotionReport, World


@dataclass
class ReachGate:
    """Checks gripper targets (x, y, z, yaw) against the YuMi arms, remembering each arm's last joint solution."""

    kinematics: YumiKinematics = field(default_factory=YumiKinematics)
    path_waypoints: int = 5
    max_joint_jump_rad: float = 0.4  # between consecutive waypoints (hardware-drivers.md §10)
    _last: dict[Arm, np.ndarray] = field(default_factory=dict)

    @classmethod
    def from_config(cls, cfg: KinematicsConfig) -> ReachGate:
        return cls(YumiKinematics(cfg))

    def check(self, arm: Arm, target: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        """Joint solution for a target, validated along the straight path from ``start``; raises a RobotFault."""
        kin = self.kinematics[arm.value]
        target = np.asarray(target, dtype=float)
        points = [target] if start is None else [
            start + (target - start) * k / self.path_waypoints for k in range(1, self.path_waypoints + 1)
        ]
        q = self._last.get(arm)
        for p in points:
            q_next = kin.check_target(p[:3], yaw=float(p[3]) if len(p) > 3 else 0.0, seed=q)
            jump = float(np.abs(q_next - q).max()) if q is not None and start is not None else 0.0
            if jump > self.max_joint_jump_rad:
                raise Unreachable(arm.value, tuple(p.tolist()), f"joint jump of {np.degrees(jump):.0f}° along the path")
            q = q_next
        self._last[arm] = q
        return q

    def move(self, world: World, targets: dict[Arm, np.ndarray], speed_mps: float = 0.3,
             force_limit_n: float | None = None) -> MotionReport:
        """Check every arm's target and path first; only if all pass does the simulated motion run."""
        for arm, target in targets.items():
            t = np.asarray(target, dtype=float)
            pose = world.gripper_pose(arm)
            goal = t if t.shape == (4,) else np.array([*t[:3], pose[3]])
            self.check(arm, goal, start=pose)
        return world.move(targets, speed_mps, force_limit_n=force_limit_n)
