"""Simulated physical-tracing views: the cable held 0.45 m up by both grippers with something ahead of the sliding
gripper (a knot, a loop, the endpoint, or plain cable). They score the stop condition.

Each view is made the way tracing makes it: the cable lies settled on the table, the two grippers pinch it 0.15 m
apart along its length, just before the feature, and lift it to the dangle height; gravity does the rest (loose
loops may fall away, knots hang under the gripper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.core import Arm, Grip, Knot
from server.sim import curves, tiers, topology
from server.sim.cable import resample_polyline
from server.sim.world import World, WorldConfig

VIEW_KINDS = ("knot", "loop", "endpoint", "straight")


@dataclass(frozen=True)
class TracingViewConfig:
    dangle_height_m: float = 0.45  # paper §IV-B
    pull_gap_m: float = 0.15  # cable between the pulling and the sliding gripper
    lead_m: tuple[float, float] = (0.06, 0.1)  # cable between the sliding gripper and the knot or loop
    stroke_m: float = 0.1  # paper: tracing pulls the cable through the caged gripper in 0.1 m segments
    stroke_speed_mps: float = 0.1
    max_strokes: int = 4
    feature_gap_m: float = 0.02  # stroke until the knot or loop starts this close to the cage (along the cable)
    endpoint_remaining_m: tuple[float, float] = (0.03, 0.06)  # cable left past the sliding gripper
    straight_remaining_m: tuple[float, float] = (0.5, 1.5)
    loop_diameter_m: tuple[float, float] = (0.06, 0.12)
    lift_speed_mps: float = 0.2
    settle_s: float = 1.5


@dataclass
class TracingView:
    kind: str  # one of VIEW_KINDS
    knot: str | None  # overhand | figure8 for knot views
    world: World
    sliding: Arm
    front: np.ndarray  # unit slide direction (base frame, horizontal)
    remaining_m: float  # cable left to trace past the sliding gripper

    @property
    def gripper(self) -> np.ndarray:
        return self.world.gripper_pose(self.sliding)[:3]


def _loop_layout(world: World, rng: np.random.Generator, cfg: TracingViewConfig) -> tuple[np.ndarray, float]:
    """Cable flat on the table with one loop (a curl) 0.9 m from the first end; returns (points, loop arclength)."""
    r = world.cfg.cable.radius_m
    length = world.cfg.cable.length_m
    t = world.cfg.table
    x0 = (t.workspace_x_m[0] + t.workspace_x_m[1]) / 2
    lead = np.column_stack([np.full(60, x0), np.linspace(-0.45, 0.45, 60), np.full(60, r)])
    loop = curves.rotate_z(curves.curl(rng.uniform(*cfg.loop_diameter_m), r), np.pi / 2)  # heading +y
    loop = loop - loop[0] + lead[-1]
    used = curves.polyline_length(lead) + curves.polyline_length(loop)
    a = loop[-1]
    rest = curves.path_of_length(
        a, np.array([a[0] - 0.25, -0.3, r]), length - used, r, rng, side=np.array([-1.0, 0.0]), max_amplitude_m=0.2
    )
    poly = curves.concat(lead, loop, rest)
    return resample_polyline(poly, world.cfg.cable.n_vertices), 0.9


def _layout(
    kind: str, seed: int, knot: str | None, world: World, rng: np.random.Generator, cfg: TracingViewConfig
) -> tuple[str | None, float, int, float | None]:
    """Put the cable on the table; returns (knot kind, sliding-grasp arclength, tracing direction +1/-1, arclength
    where the knot or loop begins in the tracing direction)."""
    length = world.cfg.cable.length_m
    if kind == "knot":
        knot = knot or str(rng.choice([k.value for k in Knot]))
        state = tiers.generate(1, seed, knot=knot, tightness="dense", position="center", world=world)
        a, b, _ = state.topology.intervals[0]
        lead = rng.uniform(*cfg.lead_m)
        if a * length >= cfg.pull_gap_m + lead + 0.05:
            return knot, a * length - lead, 1, a * length
        if (1 - b) * length < cfg.pull_gap_m + lead + 0.05:
            raise ValueError("the knot leaves no room to grasp on either side")  # tier "center" knots always do
        return knot, b * length + lead, -1, b * length
    if kind == "loop":
        points, at = _loop_layout(world, rng, cfg)
        world.set_cable(points)
        world.settle(0.5)
        return None, at - rng.uniform(*cfg.lead_m), 1, at
    world.settle(0.3)  # the reset serpentine
    rem = rng.uniform(*(cfg.endpoint_remaining_m if kind == "endpoint" else cfg.straight_remaining_m))
    return None, length - rem, 1, None


def _feature_s(world: World, kind: str, direction: int, fixed: float) -> float:
    """Arclength where the feature ahead begins: a knot's current interval (it shifts as the knot tightens), or
    the loop's fixed place on the cable."""
    if kind != "knot":
        return fixed
    topo = topology.analyze(world.cable_points())
    if not topo.intervals:
        return fixed
    length = world.cfg.cable.length_m
    a, b, _ = topo.intervals[0] if direction > 0 else topo.intervals[-1]
    return (a if direction > 0 else b) * length


def _arclength_at(world: World, i: int | None) -> float:
    p = world.cable_points()
    return float(np.linalg.norm(np.diff(p[: (i or 0) + 1], axis=0), axis=1).sum())


def build(
    kind: str,
    seed: int,
    knot: str | None = None,
    cfg: TracingViewConfig | None = None,
    world_cfg: WorldConfig | None = None,
) -> TracingView:
    """Build one view; ``knot`` (overhand | figure8) only for knot views (random if omitted)."""
    if kind not in VIEW_KINDS:
        raise ValueError(f"unknown view kind {kind!r}; choose from {', '.join(VIEW_KINDS)}")
    cfg = cfg or TracingViewConfig()
    rng = np.random.default_rng(seed)
    world = World(world_cfg)
    length = world.cfg.cable.length_m
    knot, s_slide, direction, feature_s = _layout(kind, seed, knot, world, rng, cfg)
    s_pull = s_slide - direction * cfg.pull_gap_m
    world.grasp(Arm.RIGHT, Grip.PINCH, s=s_slide / length)
    world.grasp(Arm.LEFT, Grip.PINCH, s=s_pull / length)
    pr, pl = world.gripper_pose(Arm.RIGHT), world.gripper_pose(Arm.LEFT)
    d = pr[:2] - pl[:2]
    front = d / max(float(np.linalg.norm(d)), 1e-9)
    # Lift, then stretch the held stretch to its full length along the slide direction.
    mid = (pr[:2] + pl[:2]) / 2
    h = cfg.dangle_height_m
    half = cfg.pull_gap_m / 2 * front
    world.move({Arm.RIGHT: np.array([*(mid + half), h]), Arm.LEFT: np.array([*(mid - half), h])}, cfg.lift_speed_mps)
    # Tracing strokes (paper §IV-B): cage the sliding gripper, pull the cable through it by one segment with the
    # pulling gripper, pinch again; until the feature is at the cage (a knot jams there). The pulling gripper keeps
    # its grasp and backs further each stroke: re-grasping in between is the primitive's business (issue: slack).
    pull = np.array([*(mid - half), h])
    for _ in range(cfg.max_strokes):
        before = world.pinched_vertex(Arm.RIGHT)
        ahead = (
            (_feature_s(world, kind, direction, feature_s) - _arclength_at(world, before)) * direction
            if feature_s is not None
            else 0.0
        )
        if ahead <= cfg.feature_gap_m:
            break
        world.set_grip(Arm.RIGHT, Grip.CAGE)
        pull = pull - np.array([*(min(cfg.stroke_m, ahead) * front), 0.0])
        world.move({Arm.LEFT: pull}, cfg.stroke_speed_mps)
        world.set_grip(Arm.RIGHT, Grip.PINCH)
    world.settle(cfg.settle_s)
    s_now = _arclength_at(world, world.pinched_vertex(Arm.RIGHT))
    remaining = length - s_now if direction > 0 else s_now
    return TracingView(kind, knot, world, Arm.RIGHT, np.array([front[0], front[1], 0.0]), float(remaining))
