"""Kinematics of the YuMi's two 7-DoF arms: forward kinematics, Jacobian, numerical IK and the motion gate.

The parameter table is our own, written from the joint origins, axes and limits in design/hardware-drivers.md §9
(URDF chain order: joints 1, 2, 7, 3, 4, 5, 6). Every target passes ``check_target`` in sim and on hardware, so
an unreachable, joint-limited or near-singular target raises a typed fault (failure mode F) instead of moving.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from server.robot.faults import JointLimit, NearSingularity, Unreachable
from server.robot.yumi import ik_kernels


@dataclass(frozen=True)
class Joint:
    name: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float


HALF_PI = math.pi / 2


def _arm_joints(side: str) -> tuple[Joint, ...]:
    s = side
    if s == "left":
        j1 = Joint("joint_1", (0.05355, 0.07250, 0.41492), (0.9781, -0.5716, 2.3180), -2.9409, 2.9409, 3.1416)
    else:
        j1 = Joint("joint_1", (0.05355, -0.07250, 0.41492), (-0.9795, -0.5682, -2.3155), -2.9409, 2.9409, 3.1416)
    return (
        j1,
        Joint("joint_2", (0.03, 0.0, 0.1), (HALF_PI, 0.0, 0.0), -2.5045, 0.7592, 3.1416),
        Joint("joint_7", (-0.03, 0.17283, 0.0), (-HALF_PI, 0.0, 0.0), -2.9409, 2.9409, 3.1416),
        Joint("joint_3", (-0.04188, 0.0, 0.07873), (HALF_PI, -HALF_PI, 0.0), -2.1555, 1.3963, 3.1416),
        Joint("joint_4", (0.0405, 0.16461, 0.0), (-HALF_PI, 0.0, 0.0), -5.0615, 5.0615, 6.9813),
        Joint("joint_5", (-0.027, 0.0, 0.10039), (HALF_PI, 0.0, 0.0), -1.5359, 2.4086, 6.9813),
        Joint("joint_6", (0.027, 0.029, 0.0), (-HALF_PI, 0.0, 0.0), -3.9968, 3.9968, 6.9813),
    )


# A well-conditioned pose, gripper pointing down (URDF order). The right arm's mirror image negates URDF joints
# 1, 7, 4 and 6 (found numerically: it lands within 8 mm of the mirrored left pose; the URDF is not exactly
# symmetric).
L_NICE_STATE = np.deg2rad([-71.53, -62.91, 61.10, 17.98, 108.93, 75.66, 139.55])
R_NICE_STATE = L_NICE_STATE * np.array([-1, 1, -1, 1, -1, 1, -1])


@dataclass(frozen=True)
class KinematicsConfig:
    """Tool and gate settings. Thresholds are starting values to tune on hardware (hardware-drivers.md §10)."""

    tcp_offset_m: float = 0.1325  # ABB white fingers, along the tool z axis
    flange_offset_m: float = 0.007  # link 7 to gripper base
    sigma_min_limit: float = 0.05
    joint_margin_rad: float = math.radians(5.0)
    position_tol_m: float = 1e-3
    orientation_tol_rad: float = math.radians(1.0)
    restarts: int = 8
    iterations: int = 200
    damping: float = 0.02
    max_step_rad: float = 0.3  # largest joint change per IK iteration
    restart_key_m: float = 1e-4  # restarts are drawn per target rounded to this (and to this in radians of yaw)
    seed: int = 0
    workspace_x_m: tuple[float, float] = (0.10, 0.70)
    workspace_y_m: tuple[float, float] = (-0.60, 0.60)
    workspace_z_m: tuple[float, float] = (0.0, 0.80)


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _rot_z(q: float) -> np.ndarray:
    c, s = math.cos(q), math.sin(q)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def down_orientation(yaw: float) -> np.ndarray:
    """Tool rotation pointing straight down (tool z = -world z), jaws rotated by ``yaw`` about the vertical."""
    return _rot_z(yaw) @ np.diag([1.0, -1.0, -1.0])


@dataclass
class ArmKinematics:
    """Kinematics of one arm in the robot base frame."""

    side: str
    cfg: KinematicsConfig = field(default_factory=KinematicsConfig)

    def __post_init__(self) -> None:
        if self.side not in ("left", "right"):
            raise ValueError(f"arm must be 'left' or 'right', got {self.side!r}")
        self.joints = _arm_joints(self.side)
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        self._origins = [(np.array(j.xyz), _rpy_matrix(*j.rpy)) for j in self.joints]
        self._xyz = np.array([o[0] for o in self._origins])
        self._rot = np.array([o[1] for o in self._origins])
        self.nice = L_NICE_STATE if self.side == "left" else R_NICE_STATE
        self._rng = np.random.default_rng(self.cfg.seed)

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Joint axes and positions (world, 7 x 3 each) for the Jacobian, plus the TCP position and rotation.
        (Link 7 → gripper base: flange offset along z, turned pi; then the TCP along the tool z.)"""
        return ik_kernels.frames(
            self._xyz, self._rot, np.asarray(q, dtype=np.float64), self.cfg.flange_offset_m, self.cfg.tcp_offset_m
        )

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (m) and rotation matrix for joint angles q (URDF order, rad)."""
        _, _, p, r = self.frames(np.asarray(q, dtype=float))
        return p, r

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6 x 7): linear rows first, then angular."""
        axes, points, p, _ = self.frames(q)
        return ik_kernels.jacobian(axes, points, p)

    def sigma_min(self, q: np.ndarray) -> float:
        return float(np.linalg.svd(self.jacobian(q), compute_uv=False)[-1])

    def manipulability(self, q: np.ndarray) -> float:
        """Yoshikawa's measure sqrt(det(J J^T))."""
        j = self.jacobian(q)
        return float(math.sqrt(max(np.linalg.det(j @ j.T), 0.0)))

    def _solve(self, position: np.ndarray, rotation: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
        c = self.cfg
        ok, q = ik_kernels.solve(
            self._xyz,
            self._rot,
            c.flange_offset_m,
            c.tcp_offset_m,
            self.lower,
            self.upper,
            np.asarray(position, dtype=np.float64),
            np.asarray(rotation, dtype=np.float64),
            np.asarray(q0, dtype=np.float64),
            c.iterations,
            c.damping,
            c.position_tol_m,
            c.orientation_tol_rad,
            c.max_step_rad,
        )
        return q if ok else None

    def _starts(self, seeds: list[np.ndarray] | None, target: np.ndarray | None = None) -> Iterator[np.ndarray]:
        """Given seeds, the nice state, then random restarts. The restarts are drawn from the target itself, so a
        pose gets the same answer whenever it is asked (a planner's check and the motion's own agree)."""
        yield from (np.asarray(q, dtype=float) for q in (seeds or []))
        yield self.nice
        if target is None:
            rng = self._rng
        else:
            key = np.round(np.asarray(target, dtype=np.float64) / self.cfg.restart_key_m).astype(np.int64)
            rng = np.random.default_rng([self.cfg.seed, *[int(k) & 0x7FFFFFFF for k in key]])
        for _ in range(self.cfg.restarts):
            yield rng.uniform(self.lower, self.upper)

    def ik(self, position: np.ndarray, rotation: np.ndarray, seeds: list[np.ndarray] | None = None) -> list[np.ndarray]:
        """All distinct solutions found from the seeds (given seeds, the nice state, then random restarts)."""
        sols: list[np.ndarray] = []
        for q0 in self._starts(seeds):
            q = self._solve(np.asarray(position, dtype=float), rotation, q0)
            if q is not None and not any(np.allclose(q, s, atol=1e-2) for s in sols):
                sols.append(q)
        return sols

    def _passes(self, q: np.ndarray) -> bool:
        """Inside the joint margins and above the singularity limit: what the gate requires."""
        c = self.cfg
        in_margin = ((q - self.lower) > c.joint_margin_rad).all() and ((self.upper - q) > c.joint_margin_rad).all()
        return bool(in_margin and self.sigma_min(q) >= c.sigma_min_limit)

    def _acceptable(self, q: np.ndarray) -> bool:
        c = self.cfg
        in_margin = ((q - self.lower) > c.joint_margin_rad).all() and ((self.upper - q) > c.joint_margin_rad).all()
        return bool(in_margin and self.sigma_min(q) >= 2 * c.sigma_min_limit)

    def check_target(
        self, position: np.ndarray, yaw: float = 0.0, seed: np.ndarray | None = None, rotation: np.ndarray | None = None
    ) -> np.ndarray:
        """Validated joint solution for a gripper-down target, or a typed fault (failure mode F)."""
        c = self.cfg
        position = np.asarray(position, dtype=float)
        rot = down_orientation(yaw) if rotation is None else rotation
        target = (*position.tolist(), yaw)
        box = ((c.workspace_x_m, 0), (c.workspace_y_m, 1), (c.workspace_z_m, 2))
        for (lo, hi), k in box:
            if not lo <= position[k] <= hi:
                raise Unreachable(self.side, target, f"{'xyz'[k]} = {position[k]:.3f} m is outside [{lo}, {hi}]")
        sols: list[np.ndarray] = []
        for k, q0 in enumerate(self._starts([seed] if seed is not None else None, np.array(target))):
            q = self._solve(position, rot, q0)
            if q is None:
                continue
            if seed is not None and k == 0 and self._passes(q):
                return q  # along a path: stay on the seed's branch while it passes the gate
            if seed is None and self._acceptable(q):  # well inside limits and well-conditioned: done
                return q
            sols.append(q)
        if not sols:
            raise Unreachable(self.side, target, "no inverse-kinematics solution")
        margin_ok = [
            s
            for s in sols
            if ((s - self.lower) > c.joint_margin_rad).all() and ((self.upper - s) > c.joint_margin_rad).all()
        ]
        if not margin_ok:
            s = sols[0]
            gap = np.minimum(s - self.lower, self.upper - s)
            k = int(np.argmin(gap))
            raise JointLimit(
                self.side,
                target,
                "every solution is at a joint limit",
                joint=self.joints[k].name,
                value_rad=float(s[k]),
            )
        sig = [self.sigma_min(s) for s in margin_ok]
        best = int(np.argmax(sig))
        if sig[best] < c.sigma_min_limit:
            raise NearSingularity(self.side, target, "near a singular configuration", sigma_min=sig[best])
        if seed is not None:
            # Along a path, stay on the seed's branch: the closest solution that still passes the gate.
            ok = [s for s, g in zip(margin_ok, sig, strict=True) if g >= c.sigma_min_limit]
            return min(ok, key=lambda s: float(np.abs(s - seed).max()))
        return margin_ok[best]


@dataclass
class YumiKinematics:
    """Both arms of the YuMi."""

    cfg: KinematicsConfig = field(default_factory=KinematicsConfig)

    def __post_init__(self) -> None:
        self.arms = {"left": ArmKinematics("left", self.cfg), "right": ArmKinematics("right", self.cfg)}

    def __getitem__(self, side: str) -> ArmKinematics:
        return self.arms[side]
