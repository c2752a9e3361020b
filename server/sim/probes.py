"""Fidelity probes: measurements of how the simulated cable compares with the paper's real one (not pass/fail)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from server.sim import topology
from server.sim.grippers import Arm, Grip
from server.sim.world import World, WorldConfig


@dataclass(frozen=True)
class TwistProbe:
    """Result of twisting a hanging cable with the wrist, letting it coil on the table, and dangling it again."""

    turns: float
    twist_stored_rad: float  # peak change of the rod's twist angle between the two pinches after the wrist turns
    crossings_coiled: int  # self-crossings of the held stretch, seen from the side, once its ends come together
    crossings_dangled: int  # self-crossings of the hanging cable at the paper's 0.45 m dangle height
    loops_persist: bool  # the paper's failure mode C: twisted loops that do not fall away

    def to_dict(self) -> dict:
        return asdict(self)


def suspended_crossings(world: World, i: int, j: int, min_z: float = 0.03) -> int:
    """Self-crossings of the cable hanging between vertices i and j (arms along y), from above and across."""
    p = world.cable_points()[min(i, j) : max(i, j) + 1]
    hang = p[p[:, 2] > min_z]
    if len(hang) < 4:
        return 0
    # From above and across the arms (along x); along the arms the U is seen edge-on and its sides overlap.
    return max(topology.crossing_count(hang, v) for v in ([0, 0, 1.0], [1.0, 0, 0]))


def twisted_loop(turns: float = 3.0, cfg: WorldConfig | None = None) -> TwistProbe:
    """Paper failure mode C probe: does twist put into the cable by the wrist make loops that survive dangling?

    Both arms pinch a 0.9 m stretch and lift it so it hangs in a U (the grasped edges hang near vertical, so the
    wrist turns the cable about its own axis). The left wrist rolls ``turns`` times, the arms come together so the
    twisted slack can coil, then part again to the 0.45 m dangle of physical tracing; loops still hanging persist.
    """
    world = World(cfg)
    world.settle(0.3)
    world.grasp(Arm.LEFT, Grip.PINCH, s=0.35)
    world.grasp(Arm.RIGHT, Grip.PINCH, s=0.35 + 0.9 / world.cfg.cable.length_m)
    world.move({Arm.LEFT: np.array([0.45, -0.1, 0.15]), Arm.RIGHT: np.array([0.45, 0.1, 0.15])}, 0.2)
    world.move({Arm.LEFT: np.array([0.45, -0.1, 0.6]), Arm.RIGHT: np.array([0.45, 0.1, 0.6])}, 0.2)
    world.settle(1.0)
    i, j = world.pinched_vertex(Arm.LEFT), world.pinched_vertex(Arm.RIGHT)
    q0 = world.data.qpos[world.cable.twist_qpos_adr].copy()
    yaw = world.gripper_pose(Arm.LEFT)[3]
    world.move({Arm.LEFT: np.array([0.45, -0.1, 0.6, yaw + 2 * np.pi * turns])}, 0.3, wrist_speed_rps=1.5)
    world.settle(1.0)
    dq = world.data.qpos[world.cable.twist_qpos_adr] - q0
    stored = float(np.abs(dq[i + 1 : j]).max())
    world.move({Arm.LEFT: np.array([0.45, -0.02, 0.6]), Arm.RIGHT: np.array([0.45, 0.02, 0.6])}, 0.1)
    world.settle(1.5)
    p = world.cable_points()[i : j + 1]
    coiled = topology.crossing_count(p, [1.0, 0, 0])
    world.move({Arm.LEFT: np.array([0.45, -0.15, 0.45]), Arm.RIGHT: np.array([0.45, 0.15, 0.45])}, 0.1)
    world.settle(2.0)
    crossings = suspended_crossings(world, i, j)
    return TwistProbe(turns, stored, coiled, crossings, crossings > 0)
