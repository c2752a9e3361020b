"""Compiled kernels for the YuMi arm's forward kinematics, Jacobian and damped-least-squares IK: the motion gate
runs thousands of IK solves per trial (every planned grasp and waypoint). The matrices are 3 x 3 and 6 x 7, so
the products and the 6 x 6 solve are written out (no BLAS, which numba would need SciPy for)."""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _matmul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
    return out


@numba.njit(cache=True)
def _matvec3(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.array(
        [
            a[0, 0] * v[0] + a[0, 1] * v[1] + a[0, 2] * v[2],
            a[1, 0] * v[0] + a[1, 1] * v[1] + a[1, 2] * v[2],
            a[2, 0] * v[0] + a[2, 1] * v[1] + a[2, 2] * v[2],
        ]
    )


@numba.njit(cache=True)
def _rot_z(q: float) -> np.ndarray:
    c, s = math.cos(q), math.sin(q)
    m = np.zeros((3, 3))
    m[0, 0], m[0, 1], m[1, 0], m[1, 1], m[2, 2] = c, -s, s, c, 1.0
    return m


@numba.njit(cache=True)
def frames(
    xyz: np.ndarray, rot: np.ndarray, q: np.ndarray, flange: float, tcp: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint axes (n x 3) and origins (n x 3) in the base frame, and the TCP position and rotation."""
    n = xyz.shape[0]
    r = np.eye(3)
    p = np.zeros(3)
    axes = np.zeros((n, 3))
    points = np.zeros((n, 3))
    for i in range(n):
        p = p + _matvec3(r, xyz[i])
        r = _matmul3(r, rot[i])
        axes[i] = r[:, 2]
        points[i] = p
        r = _matmul3(r, _rot_z(q[i]))
    p = p + r[:, 2] * flange
    r = _matmul3(r, _rot_z(math.pi))
    p = p + r[:, 2] * tcp
    return axes, points, p, r


@numba.njit(cache=True)
def jacobian(axes: np.ndarray, points: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6 x n): linear rows first, then angular."""
    n = axes.shape[0]
    jac = np.zeros((6, n))
    for i in range(n):
        z = axes[i]
        d = p - points[i]
        jac[0, i] = z[1] * d[2] - z[2] * d[1]
        jac[1, i] = z[2] * d[0] - z[0] * d[2]
        jac[2, i] = z[0] * d[1] - z[1] * d[0]
        jac[3, i], jac[4, i], jac[5, i] = z[0], z[1], z[2]
    return jac


@numba.njit(cache=True)
def rotation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Axis-angle vector rotating r onto r_target (world frame)."""
    e = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            e[i, j] = r_target[i, 0] * r[j, 0] + r_target[i, 1] * r[j, 1] + r_target[i, 2] * r[j, 2]
    angle = math.acos(max(-1.0, min(1.0, (e[0, 0] + e[1, 1] + e[2, 2] - 1.0) / 2.0)))
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])
    nrm = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if nrm < 1e-9:  # angle near pi: the axis is a column of (e + eᵀ + 2 I) / 4 ≈ a aᵀ
        k = 0
        for i in range(1, 3):
            if e[i, i] > e[k, k]:
                k = i
        axis = np.array([(e[k, 0] + e[0, k]) / 4, (e[k, 1] + e[1, k]) / 4, (e[k, 2] + e[2, k]) / 4])
        axis[k] = (e[k, k] + 1.0) / 2.0
        nrm = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    return axis / nrm * angle


@numba.njit(cache=True)
def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve a x = b for a symmetric positive-definite a (Cholesky)."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = math.sqrt(max(s, 1e-300)) if i == j else s / low[j, j]
    y = np.zeros(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= low[k, i] * x[k]
        x[i] = s / low[i, i]
    return x


@numba.njit(cache=True)
def solve(
    xyz: np.ndarray,
    rot: np.ndarray,
    flange: float,
    tcp: float,
    lower: np.ndarray,
    upper: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray,
    q0: np.ndarray,
    iterations: int,
    damping: float,
    pos_tol: float,
    rot_tol: float,
    max_step: float,
) -> tuple[bool, np.ndarray]:
    """Damped-least-squares IK from ``q0`` within the joint limits: (converged, q)."""
    n = q0.shape[0]
    q = np.minimum(np.maximum(q0, lower), upper)
    lam = damping * damping
    for _ in range(iterations):
        axes, points, p, r = frames(xyz, rot, q, flange, tcp)
        err = np.empty(6)
        err[:3] = position - p
        err[3:] = rotation_error(rotation, r)
        if (
            math.sqrt(err[0] ** 2 + err[1] ** 2 + err[2] ** 2) < pos_tol
            and math.sqrt(err[3] ** 2 + err[4] ** 2 + err[5] ** 2) < rot_tol
        ):
            return True, q
        j = jacobian(axes, points, p)
        jjt = np.zeros((6, 6))
        for a in range(6):
            for b in range(6):
                s = 0.0
                for k in range(n):
                    s += j[a, k] * j[b, k]
                jjt[a, b] = s
            jjt[a, a] += lam
        w = _solve_spd(jjt, err)
        dq = np.zeros(n)
        step = 0.0
        for k in range(n):
            s = 0.0
            for a in range(6):
                s += j[a, k] * w[a]
            dq[k] = s
            step = max(step, abs(s))
        if step > max_step:
            dq *= max_step / step
        q = np.minimum(np.maximum(q + dq, lower), upper)
    return False, q
