"""YuMi reachability for the simulated robot: every gripper motion passes the same kinematic gate as hardware.

The simulated grippers are free bodies, so on their own they could go anywhere. ``gated_move`` checks each
target, and waypoints along the straight path to it, with the YuMi's ``ReachGate``, so a move that the real
YuMi could not make raises a typed fault (failure mode F) and the gripper does not move.
"""

from __future__ import annotations

import numpy as np

from server.core import Arm, MotionResult
from server.robot.yumi.gate import ReachGate
from server.sim.world import World


def gated_move(
    gate: ReachGate,
    world: World,
    targets: dict[Arm, np.ndarray],
    speed_mps: float = 0.3,
    force_limit_n: float | None = None,
) -> MotionResult:
    """Check every arm's target and path first; only if all pass does the simulated motion run."""
    for arm, target in targets.items():
        t = np.asarray(target, dtype=float)
        pose = world.gripper_pose(arm)
        goal = t if t.shape == (4,) else np.array([*t[:3], pose[3]])
        gate.check(arm, goal, start=pose)
    return world.move(targets, speed_mps, force_limit_n=force_limit_n)
