"""Where robot trials get their hardware. The service opens the attached robot through a ``RobotBackend``; with
no driver attached a robot trial fails with a message saying so, instead of pretending."""

from __future__ import annotations

from typing import Protocol

from server.robot.session import RobotSession


class RobotUnavailable(RuntimeError):
    """No robot is attached to this service, or it cannot be opened."""


class RobotBackend(Protocol):
    async def open(self, spec: dict) -> RobotSession: ...


class NoRobot:
    """The default: no YuMi/PhoXi driver is configured in this build."""

    async def open(self, spec: dict) -> RobotSession:
        raise RobotUnavailable("no robot is attached: the YuMi and PhoXi drivers are not configured on this service")
