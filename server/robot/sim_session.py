"""A simulated trial's backends: a tier start state with the simulated robot, camera and ground truth on it."""

from __future__ import annotations

from server.core import TrialSpec
from server.robot.session import RobotSession
from server.robot.sim_robot import SimCamera, SimCameraConfig, SimGroundTruth, SimRobot, SimRobotConfig
from server.sim import tiers
from server.sim.world import WorldConfig


def build_sim_session(
    spec: TrialSpec,
    *,
    world_cfg: WorldConfig | None = None,
    robot_cfg: SimRobotConfig | None = None,
    camera_cfg: SimCameraConfig | None = None,
) -> RobotSession:
    """Generate and settle the spec's (tier, seed) start state and put the simulated robot and camera on it."""
    state = tiers.generate(
        spec.tier,
        spec.seed,
        knot=spec.knot,
        tightness=spec.tightness,
        position=spec.position,
        separation=spec.separation,
        world_cfg=world_cfg,
    )
    world = state.world
    world.teleport_grippers_home()
    robot = SimRobot(world, robot_cfg)
    camera = SimCamera(robot, cfg=camera_cfg)
    return RobotSession(robot, camera, SimGroundTruth(robot, camera), state.summary(), world.cfg.cable.radius_m)
