"""A simulated trial's backends: a tier start state with the simulated robot, camera and ground truth on it."""

from __future__ import annotations

from server.core import TrialSpec
from server.robot.session import RobotSession
from server.robot.sim_robot import SimCamera, SimCameraConfig, SimGroundTruth, SimRobot, SimRobotConfig
from server.sim import start_cache
from server.sim.world import WorldConfig, world_config_from_env


def build_sim_session(
    spec: TrialSpec,
    *,
    world_cfg: WorldConfig | None = None,
    robot_cfg: SimRobotConfig | None = None,
    camera_cfg: SimCameraConfig | None = None,
) -> RobotSession:
    """The spec's (tier, seed) start state, from the start-state cache or generated and settled, with the simulated
    robot and camera on it. Without ``world_cfg``, the default world with ``SGTM_SIM_CABLE_VERTICES`` applied."""
    state = start_cache.generate(
        spec.tier,
        spec.seed,
        knot=spec.knot,
        tightness=spec.tightness,
        position=spec.position,
        separation=spec.separation,
        world_cfg=world_cfg or world_config_from_env(),
        cache=start_cache.StartStateCache.from_env(),
    )
    world = state.world
    world.teleport_grippers_home()
    robot = SimRobot(world, robot_cfg)
    camera = SimCamera(robot, cfg=camera_cfg)
    return RobotSession(robot, camera, SimGroundTruth(robot, camera), state.summary(), world.cfg.cable.radius_m)
