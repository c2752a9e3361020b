"""Scripted manipulations shared by the physics tests: lifts, pulls, slides, shakes and special layouts."""

from __future__ import annotations

import numpy as np

from server.core import Arm, Grip
from server.sim import curves
from server.sim.cable import resample_polyline
from server.sim.world import World


def length(world: World) -> float:
    return world.cable.arclength(data=world.data)


def lift(world: World, height: float, speed: float = 0.3) -> None:
    """Raise every gripper straight up to ``height``."""
    world.move({a: np.array([*world.gripper_pose(a)[:2], height]) for a in Arm}, speed)


def pull_ends_apart(
    world: World, separation: float, height: float = 0.4, speed: float = 0.2, slow: tuple[float, float] | None = None
) -> list[float]:
    """Pinch both ends, lift them and pull them ``separation`` apart along y; returns lengths seen on the way.

    ``slow`` = (last metres, speed): the last part of the pull, where the knot tightens, runs at its own speed."""
    world.grasp(Arm.LEFT, Grip.PINCH, s=0.0)
    world.grasp(Arm.RIGHT, Grip.PINCH, s=1.0)
    lift(world, height)
    x = 0.45
    lengths = [length(world)]
    legs = [(separation - slow[0], speed), (separation, slow[1])] if slow else [(separation, speed)]
    for sep, v in legs:
        start = {a: world.gripper_pose(a)[:3] for a in Arm}
        goal = {Arm.LEFT: np.array([x, sep / 2, height]), Arm.RIGHT: np.array([x, -sep / 2, height])}
        steps = 8 // len(legs)
        for k in range(1, steps + 1):
            world.move({a: start[a] + (goal[a] - start[a]) * k / steps for a in Arm}, v)
            lengths.append(length(world))
    return lengths


def distance_to_cable(world: World, point: np.ndarray) -> tuple[float, float]:
    """Distance from a point to the cable's centreline, and the (fractional) vertex index of the closest point."""
    p = world.cable_points()
    a, b = p[:-1], p[1:]
    ab = b - a
    t = np.clip(((point - a) * ab).sum(1) / (ab * ab).sum(1), 0.0, 1.0)
    q = a + t[:, None] * ab
    d = np.linalg.norm(q - point, axis=1)
    k = int(np.argmin(d))
    return float(d[k]), k + float(t[k])


def cage_slide(
    world: World,
    distance: float,
    pinch_vertex: int = 0,
    cage_offset: int = 6,
    step: float = 0.01,
    speed: float = 0.2,
    force_limit_n: float | None = None,
) -> list[tuple[float, float, float]]:
    """Left pinches a vertex, right cages ``cage_offset`` vertices away; both lift; right slides away from left.

    The cage moves along the cable toward the side it started on (toward the USB-A end for a negative offset).
    Returns (distance from the cage to the cable, arclength index in the cage, load on the cage) after each step;
    stops early when a guarded step is stopped by the force limit.
    """
    n = world.cable.n
    world.grasp(Arm.LEFT, Grip.PINCH, s=pinch_vertex / (n - 1))
    world.grasp(Arm.RIGHT, Grip.CAGE, s=(pinch_vertex + cage_offset) / (n - 1))
    pl, pr = world.gripper_pose(Arm.LEFT), world.gripper_pose(Arm.RIGHT)
    d = pr[:3] - pl[:3]
    d[2] = 0.0
    d /= np.linalg.norm(d)
    yaw = float(np.arctan2(d[1], d[0]) - np.pi / 2)
    start_l = np.array([0.45, 0.0, 0.45]) - 0.3 * d
    start_r = start_l + 0.1 * d
    world.move({Arm.LEFT: np.array([*start_l, yaw]), Arm.RIGHT: np.array([*start_r, yaw])}, 0.3)

    def sample() -> tuple[float, float, float]:
        dist, idx = distance_to_cable(world, world.gripper_pose(Arm.RIGHT)[:3])
        return dist, idx, float(np.linalg.norm(world.gripper_load(Arm.RIGHT)))

    trace = [sample()]
    k_max = round(distance / step)
    for k in range(1, k_max + 1):
        report = world.move(
            {Arm.RIGHT: np.array([*(start_r + d * distance * k / k_max), yaw])}, speed, force_limit_n=force_limit_n
        )
        trace.append(sample())
        if report.stopped_by_force:
            break
    return trace


def shake(
    world: World,
    arm: Arm,
    height: float = 0.7,
    radius: float = 0.1,
    angle: float = 1.0,
    frequency: float = 1.5,
    cycles: int = 3,
    max_joint_speed: float = 6.98,
) -> list[float]:
    """The paper's shake: lift to ``height`` and swing the grasp point on an arc of ``radius`` about the wrist
    (±angle, i.e. 2 rad peak to peak, at 1.5 Hz, 3 times), clamped to the YuMi wrist speed. Returns lengths."""
    pose = world.gripper_pose(arm)
    world.move({arm: np.array([pose[0], pose[1], height])}, 0.4)
    center = world.gripper_pose(arm)[:3] + np.array([0.0, 0.0, radius])
    omega = 2 * np.pi * frequency
    amp = min(angle, max_joint_speed / omega)
    dt = 0.01
    t = np.arange(0.0, cycles / frequency, dt)
    phi = amp * np.sin(omega * t)
    pts = center[None, :] + radius * np.stack([np.sin(phi), np.zeros_like(phi), -np.cos(phi)], 1)
    sp = np.column_stack([pts, np.full(len(t), pose[3])])
    lengths = []
    for k in range(0, len(sp), 10):
        world.track({arm: sp[k : k + 10]}, dt, settle_s=0.0)
        lengths.append(length(world))
    world.settle(0.5)
    lengths.append(length(world))
    return lengths


def curl_layout(world: World, diameter: float = 0.13) -> tuple[np.ndarray, tuple[float, float]]:
    """A cable lying flat with one unknotted loop in the middle of a straight stretch.

    Returns the points and the arclength fractions (s_a, s_b) where the loop starts and ends.
    """
    r = world.cfg.cable.radius_m
    L = world.cfg.cable.length_m
    loop = curves.rotate_z(curves.curl(diameter, r), np.pi / 2)  # runs along +y
    loop = loop - loop[0] + np.array([0.35, -0.1, 0.0])
    lead_in = np.linspace(loop[0] - [0, 0.35, 0], loop[0], 30)
    lead_out = np.linspace(loop[-1], loop[-1] + [0, 0.35, 0], 30)
    middle = curves.concat(lead_in, loop, lead_out)
    rest = (L - curves.polyline_length(middle)) / 2
    rng = np.random.default_rng(0)
    head = curves.path_of_length(middle[0], np.array([0.60, -0.50]), rest, r, rng, side=np.array([1.0, 0.0]))
    tail = curves.path_of_length(middle[-1], np.array([0.60, 0.45]), rest, r, rng, side=np.array([1.0, 0.0]))
    full = curves.concat(head[::-1], middle, tail)
    n = world.cfg.cable.n_vertices
    pts = curves.trim_to_length(resample_polyline(full, 8 * n), L, n)
    s_loop_start = curves.polyline_length(head) + 0.35
    s_loop_end = s_loop_start + curves.polyline_length(loop)
    return pts, (s_loop_start / L, s_loop_end / L)


def dangle(world: World, s_a: float, s_b: float, height: float = 0.45, gap: float = 0.3, wait: float = 2.0) -> None:
    """Pinch two cable points and hold them ``height`` above the table, ``gap`` apart: the cable between hangs."""
    world.grasp(Arm.LEFT, Grip.PINCH, s=s_a)
    world.grasp(Arm.RIGHT, Grip.PINCH, s=s_b)
    lift(world, 0.15)
    world.move({Arm.LEFT: np.array([0.45, -gap / 2, height]), Arm.RIGHT: np.array([0.45, gap / 2, height])}, 0.2)
    world.settle(wait)


def gripper_over_last_end(seed: int = 1):
    """A settled tier-0 pile with the right gripper hovering 3 cm over the cable's last end (hiding it from above)."""
    from server.sim import tiers

    state = tiers.generate(0, seed)
    end = state.world.cable_points()[-1]
    state.world.place_grippers({Arm.RIGHT: np.array([end[0], end[1], 0.03, 0.0])})
    return state, end
