"""Where robot trials get their hardware. The service opens the attached robot through a ``RobotBackend``; with
no driver attached a robot trial fails with a message saying so, instead of pretending."""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any, Protocol

from server.config import Settings
from server.robot.faults import RobotFault
from server.robot.lab_config import LabConfig
from server.robot.phoxi.calibration import CalibrationError
from server.robot.session import RobotSession
from server.robot.yumi.driver import YumiRobot


class RobotUnavailable(RuntimeError):
    """No robot is attached to this service, or it cannot be opened."""


class RobotBackend(Protocol):
    async def open(self, spec: dict) -> RobotSession: ...


class NoRobot:
    """The default: no YuMi/PhoXi driver is configured in this build."""

    async def open(self, spec: dict) -> RobotSession:
        raise RobotUnavailable("no robot is attached: the YuMi and PhoXi drivers are not configured on this service")


def robot_backend_of(settings: Settings) -> RobotBackend | None:
    """The robot a process's settings attach: the lab's (``robot_config``), the simulator stand-in, or none."""
    if settings.robot_config is not None:
        return LabRobot(LabConfig.load(settings.robot_config))
    if settings.robot_standin:
        return SimulatorStandIn()
    return None


class SimulatorStandIn:
    """The simulator behind the robot backend interface: robot trials run on a simulated YuMi and PhoXi for the
    trial's (tier, seed), so the one-robot slot can be exercised without a robot (``robot_standin``)."""

    async def open(self, spec: dict[str, Any]) -> RobotSession:
        from server.core import TrialSpec
        from server.robot.sim_session import build_sim_session

        return await asyncio.to_thread(build_sim_session, TrialSpec(tier=spec["tier"], seed=spec["seed"]))


class LabRobot:
    """The lab's YuMi and PhoXi from its config, connected for each robot trial and closed after it."""

    def __init__(self, cfg: LabConfig) -> None:
        self.cfg = cfg

    async def open(self, spec: dict[str, Any]) -> RobotSession:
        robot = YumiRobot(self.cfg.yumi)
        try:
            camera = self.cfg.camera()
            await robot.connect()
        except (RobotFault, CalibrationError) as e:
            await robot.close()
            raise RobotUnavailable(f"the robot cannot be opened: {e}") from e
        try:
            await camera.connect()
        except RobotFault as e:
            await robot.close()
            with contextlib.suppress(Exception):
                await camera.close()
            raise RobotUnavailable(f"the camera cannot be opened: {e}") from e
        return RobotSession(robot, camera)
