"""Fidelity probes: measurements of how the simulated cable compares with the paper's real one (not pass/fail)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from server.core import Arm, Grip
from server.sim import topology
from server.sim.torsion import edge_twist
from server.sim.world import World, WorldConfig


@dataclass(frozen=True)
class TwistProbe:
    """Result of twisting a held cable with the wrist, letting it coil, dangling it, laying it on the table and
    letting go, then picking it up again."""

    turns: float
    seed: int
    twist_stored_rad: float  # peak change of the rod's twist angle between the two pinches after the wrist turns
    crossings_coiled: int  # self-crossings of the held stretch, seen from the side, once its ends come together
    crossings_dangled: int  # self-crossings of the hanging cable at the paper's 0.45 m dangle height
    loops_persist: bool  # the paper's failure mode C: twisted loops that do not fall away
    twist_laid_rad: float  # the rod's twist in the stretch laid flat on the table, still held
    twist_retained_on_table: float | None  # the fraction of it left after 5 s lying released (None: none laid)
    crossings_after_table: int  # self-crossings still hanging once the stretch is picked up and dangled again
    loops_persist_after_table: bool

    def to_dict(self) -> dict:
        return asdict(self)


def suspended_crossings(world: World, i: int, j: int, min_z: float = 0.03) -> int:
    """Self-crossings of the cable hanging between vertices i and j (arms along y), from above and across."""
    p = world.cable_points()[min(i, j) : max(i, j) + 1]
    hang = p[p[:, 2] > min_z]
    if len(hang) < 4:
        return 0
    # From above and across the arms (along x); along the arms the U is seen edge-on and its sides overlap.
    return max(topology.crossing_count(hang, v) for v in (np.array([0, 0, 1.0]), np.array([1.0, 0, 0])))


def _pinched(world: World, arm: Arm) -> int:
    v = world.pinched_vertex(arm)
    if v is None:
        raise RuntimeError(f"the {arm} gripper let go of the cable during the probe")
    return v


def _twist_between(world: World, i: int, j: int) -> float:
    """The rod's total twist between vertices i and j (rad)."""
    tw = edge_twist(world.cable_points(), world.data.plastic, world.data.qpos[world.cable.twist_qpos_adr])
    return float(tw[min(i, j) : max(i, j)].sum())


@dataclass(frozen=True)
class ProbeConfig:
    stretch_m: float = 0.9  # the held stretch
    start_s: tuple[float, float] = (0.25, 0.45)  # where it starts along the cable (drawn per seed)
    lift_z_m: float = 0.6
    dangle_z_m: float = 0.45  # paper: the tracing dangle height
    laid_half_m: float = 0.3  # the stretch is laid on the table with the arms this far either side of the middle
    laid_z_m: float = 0.01
    on_table_s: float = 5.0  # released on the table this long
    back_off_m: float = 0.05
    min_laid_twist_rad: float = 1.0  # less twist than this laid down is no stored twist to retain


def twisted_loop(
    turns: float = 3.0, seed: int = 0, cfg: WorldConfig | None = None, probe: ProbeConfig | None = None
) -> TwistProbe:
    """Paper failure mode C probe: does twist put into the cable by the wrist make loops that survive dangling,
    and survive lying on the table released (twist a real cable keeps) and being picked up again?

    Both arms pinch a 0.9 m stretch and lift it so it hangs in a U (the grasped edges hang near vertical, so the
    wrist turns the cable about its own axis). The left wrist rolls ``turns`` times, the arms come together so the
    twisted slack can coil, then part again to the 0.45 m dangle of physical tracing; loops still hanging persist.
    Then the arms lay the stretch on the table, let go for 5 s, pinch the same two points again and dangle it.
    """
    pc = probe or ProbeConfig()
    rng = np.random.default_rng([seed, 77])
    world = World(cfg)
    world.settle(0.3)
    s0 = float(rng.uniform(*pc.start_s))
    world.grasp(Arm.LEFT, Grip.PINCH, s=s0)
    world.grasp(Arm.RIGHT, Grip.PINCH, s=s0 + pc.stretch_m / world.cfg.cable.length_m)
    x = 0.45
    world.move({Arm.LEFT: np.array([x, -0.1, 0.15]), Arm.RIGHT: np.array([x, 0.1, 0.15])}, 0.2)
    world.move({Arm.LEFT: np.array([x, -0.1, pc.lift_z_m]), Arm.RIGHT: np.array([x, 0.1, pc.lift_z_m])}, 0.2)
    world.settle(1.0)
    i, j = _pinched(world, Arm.LEFT), _pinched(world, Arm.RIGHT)
    q0 = world.data.qpos[world.cable.twist_qpos_adr].copy()
    yaw = world.gripper_pose(Arm.LEFT)[3]
    world.move({Arm.LEFT: np.array([x, -0.1, pc.lift_z_m, yaw + 2 * np.pi * turns])}, 0.3, wrist_speed_rps=1.5)
    world.settle(1.0)
    dq = world.data.qpos[world.cable.twist_qpos_adr] - q0
    stored = float(np.abs(dq[i + 1 : j]).max())
    world.move({Arm.LEFT: np.array([x, -0.02, pc.lift_z_m]), Arm.RIGHT: np.array([x, 0.02, pc.lift_z_m])}, 0.1)
    world.settle(1.5)
    coiled = topology.crossing_count(world.cable_points()[i : j + 1], np.array([1.0, 0, 0]))
    dangle = {Arm.LEFT: np.array([x, -0.15, pc.dangle_z_m]), Arm.RIGHT: np.array([x, 0.15, pc.dangle_z_m])}
    world.move(dangle, 0.1)
    world.settle(2.0)
    crossings = suspended_crossings(world, i, j)
    # Lay the stretch on the table and let go.
    h = pc.laid_half_m
    world.move({Arm.LEFT: np.array([x, -h, pc.dangle_z_m]), Arm.RIGHT: np.array([x, h, pc.dangle_z_m])}, 0.1)
    world.move({Arm.LEFT: np.array([x, -h, pc.laid_z_m]), Arm.RIGHT: np.array([x, h, pc.laid_z_m])}, 0.1)
    world.settle(1.0)
    laid = _twist_between(world, i, j)
    for arm in Arm:
        world.set_grip(arm, Grip.OPEN)
    up = pc.laid_z_m + pc.back_off_m
    world.move({Arm.LEFT: np.array([x, -h, up]), Arm.RIGHT: np.array([x, h, up])}, 0.1)
    world.settle(pc.on_table_s)
    rest = _twist_between(world, i, j)
    retained = rest / laid if abs(laid) >= pc.min_laid_twist_rad else None
    # Pick the same two points up again and dangle them.
    p = world.cable_points()
    world.grasp(Arm.LEFT, Grip.PINCH, point=p[i])
    world.grasp(Arm.RIGHT, Grip.PINCH, point=p[j])
    world.move(dangle, 0.1)
    world.settle(2.0)
    after = suspended_crossings(world, _pinched(world, Arm.LEFT), _pinched(world, Arm.RIGHT))
    return TwistProbe(turns, seed, stored, coiled, crossings, crossings > 0, laid, retained, after, after > 0)
