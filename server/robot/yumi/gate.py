"""The YuMi motion gate (failure mode F): every gripper target, and waypoints along the path to it, is checked
against both arms' kinematics before anything moves, on the simulator and on the real robot alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from server.core import Arm
from server.robot.faults import RobotFault, Unreachable
from server.robot.yumi.kinematics import ArmKinematics, KinematicsConfig, YumiKinematics


@dataclass
class ReachGate:
    """Checks gripper targets (x, y, z, yaw) against the YuMi arms, remembering each arm's last joint solution."""

    kinematics: YumiKinematics = field(default_factory=YumiKinematics)
    path_waypoints: int = 5  # at least this many checks along a path
    waypoint_step_m: float = 0.05  # and one every 5 cm
    waypoint_step_rad: float = 0.15  # and one every 0.15 rad of wrist turn, so joint jumps stay comparable
    max_joint_jump_rad: float = 0.4  # between consecutive waypoints (hardware-drivers.md §10)
    fresh_retries: int = 2  # IK attempts from new random restarts after a seeded one fails
    linear_max_m: float = 0.25  # moves up to this long are linear (MoveL); longer ones joint-space planned
    # False: a joint jump the subdivision cannot remove re-plans the segment in joint space (counted in
    # ``replans``) instead of refusing it, as the original code's planner did.
    strict_paths: bool = True
    replans: int = 0
    _last: dict[Arm, np.ndarray] = field(default_factory=dict)

    @classmethod
    def from_config(cls, cfg: KinematicsConfig) -> ReachGate:
        return cls(YumiKinematics(cfg))

    def check(self, arm: Arm, target: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        """Joint solution for a target, validated along the straight path from ``start``; raises a RobotFault."""
        kin = self.kinematics[arm.value]
        target = np.asarray(target, dtype=float)
        if start is None:
            points = [target]
        else:
            start = np.asarray(start, dtype=float)
            n = self.path_waypoints
            n = max(n, int(np.ceil(np.linalg.norm(target[:3] - start[:3]) / self.waypoint_step_m)))
            if len(target) > 3 and len(start) > 3:
                n = max(n, int(np.ceil(abs(target[3] - start[3]) / self.waypoint_step_rad)))
            points = [start + (target - start) * k / n for k in range(1, n + 1)]
        q = self._last.get(arm)
        prev = start
        # Short moves run as linear Cartesian moves and must stay on one IK branch; longer transport moves are
        # planned in joint space by the controller, so only each waypoint's reachability matters.
        linear = start is not None and float(np.linalg.norm(target[:3] - start[:3])) <= self.linear_max_m
        if not linear and not self.strict_paths:
            points = [target]  # the controller interpolates joints: only the target's reachability matters
        solved = q
        for p in points:
            solved = self._step(arm, kin, prev, p, solved, linear, depth=0)
            prev = p
        if solved is None:
            raise Unreachable(arm.value, tuple(target.tolist()), "no waypoint to solve")
        self._last[arm] = solved
        return solved

    def _solve(self, kin: ArmKinematics, p: np.ndarray, seed: np.ndarray | None) -> np.ndarray:
        """IK for one waypoint, seeded for continuity; a seeded failure retries from the nominal seeds."""
        yaw = float(p[3]) if len(p) > 3 else 0.0
        try:
            return kin.check_target(p[:3], yaw=yaw, seed=seed)
        except RobotFault as first:
            if isinstance(first, Unreachable) and "outside" in first.reason:
                raise
            err = first
        for _ in range(self.fresh_retries):  # numerical IK is incomplete: fresh random restarts
            try:
                return kin.check_target(p[:3], yaw=yaw)
            except RobotFault as e:
                err = e
        raise err

    def _step(
        self,
        arm: Arm,
        kin: ArmKinematics,
        a: np.ndarray | None,
        b: np.ndarray,
        q: np.ndarray | None,
        on_path: bool,
        depth: int,
    ) -> np.ndarray:
        """Solve waypoint ``b`` from joint state ``q`` at ``a``; a joint jump is retried on a finer subdivision
        (the IK may have switched branches between coarse waypoints) before it is refused."""
        q_next = self._solve(kin, b, q)
        if q is None or not on_path:
            return q_next
        q_next = self._nearest_turn(kin, q_next, q)
        jump = float(np.abs(q_next - q).max())
        if jump <= self.max_joint_jump_rad:
            return q_next
        if depth < 2 and a is not None:
            for k in range(1, 4):
                q = self._step(arm, kin, None, a + (b - a) * k / 4, q, True, depth + 1)
            return self._step(arm, kin, None, b, q, True, depth + 1)
        if not self.strict_paths:
            self.replans += 1
            return q_next
        raise Unreachable(arm.value, tuple(b.tolist()), f"joint jump of {np.degrees(jump):.0f}° along the path")

    def start_from(self, arm: Arm, q: np.ndarray) -> None:
        """Seed the arm's next path with its measured joint state (a real arm reports where it is)."""
        self._last[arm] = np.asarray(q, dtype=float).copy()

    def forget(self, arm: Arm) -> None:
        """Drop the arm's last joint solution (after a joint-space move the next path starts fresh)."""
        self._last.pop(arm, None)

    @staticmethod
    def _nearest_turn(kin: ArmKinematics, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """The same pose with wrist joints turned by whole revolutions toward ``ref`` where limits allow (joints
        with more than 2 pi of range reach one pose two ways; the path must not flip between them)."""
        q = q.copy()
        for j in range(len(q)):
            for k in (-1, 1):
                alt = q[j] + k * 2 * np.pi
                if kin.lower[j] <= alt <= kin.upper[j] and abs(alt - ref[j]) < abs(q[j] - ref[j]):
                    q[j] = alt
        return q
