"""Cable layouts and backends for the primitive tests: real physics, real rendering, oracle detections."""

from __future__ import annotations

import asyncio

import numpy as np

from server.robot.sim_robot import SimCamera, SimGroundTruth, SimRobot
from server.sgtm.config import SGTMConfig
from server.sgtm.context import TrialContext
from server.sgtm.primitives import Scene, run_primitive
from server.sgtm.trial import scene_inputs
from server.sim import curves
from server.sim.cable import resample_polyline
from server.sim.world import World
from server.vision.backends import make


def straightened(world: World) -> np.ndarray:
    """What a Reidemeister move leaves on an untangled cable: long straight runs joined by wide turns (as many as
    the cable's length makes; a cable longer than two runs and their turns ends in a tail)."""
    r, n, length = world.cfg.cable.radius_m, world.cfg.cable.n_vertices, world.cfg.cable.length_m
    leg = np.column_stack([np.full(80, 0.22), np.linspace(-0.42, 0.42, 80), np.full(80, r)])
    th = np.linspace(0.0, np.pi, 40)[1:-1]
    turn = np.column_stack([0.36 - 0.14 * np.cos(th), 0.42 + 0.14 * np.sin(th), np.full(len(th), r)])
    back = np.column_stack([np.full(80, 0.50), np.linspace(0.42, -0.42, 80), np.full(80, r)])
    th2 = np.linspace(0.0, np.pi, 40)[1:-1]
    turn2 = np.column_stack([0.60 - 0.10 * np.cos(th2), -0.42 - 0.10 * np.sin(th2), np.full(len(th2), r)])
    poly = curves.concat(leg, turn, back, turn2)
    rest = length - curves.polyline_length(poly)
    if rest <= 0:
        return curves.trim_to_length(poly, length, n)
    tail = np.column_stack([np.full(40, 0.70), np.linspace(-0.42, -0.42 + rest, 40), np.full(40, r)])
    return resample_polyline(curves.concat(poly, tail), n)


class Bench:
    """A simulated robot and camera on a world, with a trial context using oracle perception."""

    def __init__(self, world: World, cfg: SGTMConfig | None = None, perception: str = "oracle") -> None:
        self.world = world
        self.robot = SimRobot(world)
        self.camera = SimCamera(self.robot)
        self.truth = SimGroundTruth(self.robot, self.camera)
        self.events: list = []

        async def emit(ev, obs=None):
            self.events.append(ev)

        self.ctx = TrialContext(
            self.robot, self.camera, make(perception), cfg or SGTMConfig(), emit, 1e9, truth=self.truth
        )

    def scene(self):
        """Capture and perceive: (Scene, percept, traces)."""

        async def go():
            frame, _ = await self.ctx.observe("perceive")
            percept, mask, traces, _ = scene_inputs(self.ctx.perception, frame)
            return Scene(frame, mask, tuple(e.px for e in percept.endpoints)), percept, traces

        return asyncio.run(go())

    def run(self, scene, params):
        """Plan and execute the primitive the parameters name."""
        return asyncio.run(run_primitive(self.ctx, scene, params))

    def close(self) -> None:
        self.robot.close()
