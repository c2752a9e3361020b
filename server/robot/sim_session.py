"""A simulated trial's backends: a tier start state with the simulated robot, camera and ground truth on it."""

from __future__ import annotations

from dataclasses import dataclass

from server.robot.sim_robot import SimCamera, SimCameraConfig, SimGroundTruth, SimRobot, SimRobotConfig
from server.sim import tiers
from server.sim.world import WorldConfig


@dataclass
class SimSession:
    robot: SimRobot
    camera: SimCamera
    truth: SimGroundTruth
    start_state: dict  # the tier generator's summary (spec, topology, attempts)
    cable_radius_m: float

    def wall_profile(self) -> dict[str, float]:
        """Where the simulation's wall-clock time went so far (physics, motion checks, rendering)."""
        return self.robot.wall.to_dict()

    def close(self) -> None:
        self.robot.close()


def build_sim_session(tier: int, seed: int, *, knot: str | None = None, tightness: str | None = None,
                      position: str | None = None, separation: str | None = None,
                      world_cfg: WorldConfig | None = None, robot_cfg: SimRobotConfig | None = None,
                      camera_cfg: SimCameraConfig | None = None) -> SimSession:
    """Generate and settle the (tier, seed) start state and put the simulated robot and camera on it."""
    state = tiers.generate(tier, seed, knot=knot, tightness=tightness, position=position, separation=separation,
                           world_cfg=world_cfg)
    world = state.world
    world.teleport_grippers_home()
    robot = SimRobot(world, robot_cfg)
    camera = SimCamera(robot, cfg=camera_cfg)
    return SimSession(robot, camera, SimGroundTruth(robot, camera), state.summary(), world.cfg.cable.radius_m)
