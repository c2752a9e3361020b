"""Time-parametrised gripper paths: waypoints (x, y, z, yaw) to setpoints at a fixed rate, within the TCP speed,
acceleration and wrist-velocity limits (the controller's own time scaling, done ahead of time)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from server.core import Arm


@dataclass(frozen=True)
class MotionLimits:
    speed_mps: float = 0.3
    accel_mps2: float = 1.0
    wrist_speed_rps: float = 6.98  # YuMi joint 6 (URDF velocity limit, hardware-drivers.md §9)

    def __post_init__(self) -> None:
        if min(self.speed_mps, self.accel_mps2, self.wrist_speed_rps) <= 0:
            raise ValueError("speed, acceleration and wrist speed limits must be positive")


def trapezoid_duration(length: float, v: float, a: float) -> float:
    """Duration of a rest-to-rest trapezoidal (or triangular) profile over ``length``."""
    if length <= 0:
        return 0.0
    if length < v * v / a:
        return 2.0 * math.sqrt(length / a)
    return length / v + v / a


def trapezoid_progress(t: np.ndarray, length: float, v: float, a: float) -> np.ndarray:
    """Distance travelled at times ``t`` along a rest-to-rest profile."""
    total = trapezoid_duration(length, v, a)
    if total == 0:
        return np.zeros_like(t)
    vp = min(v, math.sqrt(length * a))  # the triangular profile's peak
    ta = vp / a
    t = np.clip(t, 0.0, total)
    s = np.where(
        t < ta,
        0.5 * a * t**2,
        np.where(t > total - ta, length - 0.5 * a * (total - t) ** 2, 0.5 * a * ta**2 + vp * (t - ta)),
    )
    return np.clip(s, 0.0, length)


def plan(paths: Mapping[Arm, np.ndarray], limits: MotionLimits, dt: float) -> tuple[dict[Arm, np.ndarray], float]:
    """Sample synchronised setpoints for each arm's waypoint list (K x 4 arrays starting at the current pose).

    Each arm's path is measured in a combined metric (metres, with wrist turns counted at the speed ratio), so
    the wrist never exceeds its velocity limit; all arms share one duration so they start and stop together.
    Returns ({arm: T x 4 setpoints}, duration_s).
    """
    ratio = limits.speed_mps / limits.wrist_speed_rps
    measured: dict[Arm, tuple[np.ndarray, np.ndarray]] = {}
    for arm, w in paths.items():
        w = np.asarray(w, dtype=np.float64)
        seg = np.diff(w, axis=0)
        d = np.maximum(np.linalg.norm(seg[:, :3], axis=1), np.abs(seg[:, 3]) * ratio)
        measured[arm] = (w, np.concatenate([[0.0], np.cumsum(d)]))
    duration = max(trapezoid_duration(c[-1], limits.speed_mps, limits.accel_mps2) for _, c in measured.values())
    n = max(2, math.ceil(duration / dt) + 1)
    t = np.linspace(0.0, duration, n)
    out: dict[Arm, np.ndarray] = {}
    for arm, (w, c) in measured.items():
        if c[-1] == 0:
            out[arm] = np.repeat(w[:1], n, axis=0)
            continue
        # Every arm follows the same normalised profile, scaled to its own path length.
        length = float(c[-1])
        u = trapezoid_progress(t, length, *_scaled(duration, length, limits))
        out[arm] = np.column_stack([np.interp(u, c, w[:, k]) for k in range(4)])
    return out, duration


def _scaled(duration: float, length: float, limits: MotionLimits) -> tuple[float, float]:
    """Speed and acceleration that make a profile over ``length`` last exactly ``duration`` (same shape as the
    longest arm's)."""
    v, a = limits.speed_mps, limits.accel_mps2
    own = trapezoid_duration(length, v, a)
    k = own / duration if duration > 0 else 1.0
    return v * k, a * k * k
