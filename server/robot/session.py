"""The backends one trial runs on, in one shape for the simulator and for hardware."""

from __future__ import annotations

import asyncio
import inspect
from dataclasses import dataclass, field
from typing import Any

from server.robot.protocols import BimanualRobot, DepthCamera, GroundTruthSource


@dataclass
class RobotSession:
    """A robot, its camera and, on the simulator, the ground-truth side channel (None on hardware)."""

    robot: BimanualRobot
    camera: DepthCamera
    truth: GroundTruthSource | None = None
    start_state: dict[str, Any] = field(default_factory=dict)  # the simulator's start-state summary; empty on hardware
    cable_radius_m: float = 0.0025

    def wall_profile(self) -> dict[str, float]:
        """Where a simulation's wall-clock time went (physics, motion checks, rendering); empty on hardware."""
        profile = getattr(self.robot, "wall_profile", None)
        return profile() if callable(profile) else {}

    def close(self) -> None:
        closer = getattr(self.robot, "close", None)
        if callable(closer):
            closer()

    async def aclose(self) -> None:
        """Close the drivers: a coroutine closer (hardware) is awaited, a blocking one (the simulator's worker
        thread) runs off the event loop."""
        parts: list[Any] = [self.robot]
        if id(self.camera) != id(self.robot):  # one simulator object can serve as both
            parts.append(self.camera)
        for part in parts:
            closer = getattr(part, "close", None)
            if inspect.iscoroutinefunction(closer):
                await closer()
            elif callable(closer) and part is self.robot:
                await asyncio.to_thread(closer)
