"""Where robot trials get their hardware. The service opens the attached robot through a ``RobotBackend``; with
no driver attached a robot trial fails with a message saying so, instead of pretending."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from server.robot.protocols import BimanualRobot, DepthCamera, GroundTruth


class RobotUnavailable(RuntimeError):
    """No robot is attached to this service, or it cannot be opened."""


@dataclass
class RobotSession:
    robot: BimanualRobot
    camera: DepthCamera
    truth: GroundTruth | None = None
    cable_radius_m: float = 0.0025
    start_state: dict = field(default_factory=dict)

    def close(self) -> None:
        closer = getattr(self.robot, "close", None)
        if callable(closer):
            closer()


class RobotBackend(Protocol):
    async def open(self, spec: dict) -> RobotSession: ...


class NoRobot:
    """The default: no YuMi/PhoXi driver is configured in this build."""

    async def open(self, spec: dict) -> RobotSession:
        raise RobotUnavailable("no robot is attached: the YuMi and PhoXi drivers are not configured on this service")
