"""What a primitive runs with: the robot, the camera, perception, the config, the event stream and the clock."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal, TypeVar

import numpy as np

from server.core import CameraModel, Observation
from server.robot.protocols import BimanualRobot, DepthCamera, GroundTruthSource
from server.sgtm.config import SGTMConfig
from server.sgtm.events import Captured, TrialEvent
from server.vision.backends.base import PerceptionBackend
from server.vision.frame import Frame

Emit = Callable[[TrialEvent, Observation | None], Awaitable[None]]
T = TypeVar("T")
ComputeKind = Literal["perception", "planning"]


def frame_of(obs: Observation, truth: dict[str, Any] | None = None) -> Frame:
    """A robot observation as perception's frame."""
    k = obs.intrinsics
    cam = CameraModel(k.fx, k.fy, k.cx, k.cy, k.width, k.height, np.asarray(obs.T_base_camera))
    return Frame(obs.depth, obs.intensity, obs.points, cam, truth)


class TrialTimeout(Exception):
    """The trial clock passed its cap; primitives stop at the next safe point."""


class TrialCancelled(Exception):
    """An operator cancelled the trial; it stops at the next safe point."""


class CancelPoints:
    """The robot as primitives see it: each motion command is a safe point where a cancel takes effect, so a
    cancelled trial stops between two motions instead of at the end of a long primitive."""

    GUARDED = frozenset({"home", "move", "set_grip", "rotate_wrist", "wait"})

    def __init__(self, robot: BimanualRobot, cancel: asyncio.Event) -> None:
        self._robot, self._cancel = robot, cancel

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._robot, name)
        if name not in self.GUARDED:
            return attr

        async def guarded(*args: Any, **kwargs: Any) -> Any:
            if self._cancel.is_set():
                raise TrialCancelled()
            return await attr(*args, **kwargs)

        return guarded


@dataclass
class TimeBooks:
    """Where the trial clock went besides robot motion: perception and planning compute, camera exposures (s)."""

    perception_s: float = 0.0
    planning_s: float = 0.0
    capture_s: float = 0.0

    def copy(self) -> TimeBooks:
        return replace(self)

    def since(self, earlier: TimeBooks) -> TimeBooks:
        return TimeBooks(**{f.name: getattr(self, f.name) - getattr(earlier, f.name) for f in fields(self)})


@dataclass
class TrialContext:
    robot: BimanualRobot
    camera: DepthCamera
    perception: PerceptionBackend
    cfg: SGTMConfig
    emit: Emit
    deadline_s: float
    truth: GroundTruthSource | None = None
    cable_radius_m: float = 0.0025
    cancel: asyncio.Event = field(default_factory=asyncio.Event)
    books: TimeBooks = field(default_factory=TimeBooks)

    async def clock(self) -> float:
        return (await self.robot.state()).time_s

    async def check_time(self) -> None:
        """Raise ``TrialTimeout`` past the cap (or on cancellation): the safe point between robot calls."""
        if self.cancel.is_set():
            raise TrialCancelled()
        if await self.clock() >= self.deadline_s:
            raise TrialTimeout()

    async def compute(self, fn: Callable[[], T], kind: ComputeKind = "perception") -> tuple[T, float]:
        """Run perception or planning off the event loop; its compute time passes on the robot's clock too (a
        simulated robot books it without stepping physics, so a seeded trial repeats exactly whatever the
        machine's speed)."""
        t0 = time.perf_counter()
        out = await asyncio.to_thread(fn)
        dt = time.perf_counter() - t0
        if kind == "perception":
            self.books.perception_s += dt
        else:
            self.books.planning_s += dt
        if not self.robot.realtime:
            self.robot.add_idle_time(dt)
        return out, dt

    async def observe(self, purpose: str) -> tuple[Frame, Observation]:
        """Capture a frame (the robot must be still) and record it."""
        t0 = await self.clock()
        obs = await self.camera.capture()
        self.books.capture_s += await self.clock() - t0
        truth = self.truth.labels(obs) if self.perception.needs_ground_truth and self.truth is not None else None
        await self.emit(Captured(frame_id=obs.frame_id, purpose=purpose), obs)
        return frame_of(obs, truth), obs
