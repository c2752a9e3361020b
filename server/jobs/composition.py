"""The one place a trial is put together: a session (simulated or the robot's drivers), the trial loop, and the
sinks its events go to (the recording on disk, the service's ingest, the 3-D view). The simulated path (worker
processes, ``sgtm trial``, ``sgtm bench trials``) and the robot path both run through ``run_on_session``."""

from __future__ import annotations

import asyncio
import inspect
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from server.core import Observation, TrialSpec
from server.robot.session import RobotSession
from server.robot.sim_session import build_sim_session
from server.sgtm.config import SGTMConfig
from server.sgtm.events import TrialEvent, TrialStarted
from server.sgtm.recording import TrialRecorder
from server.sgtm.trial import TrialLoop, TrialRun
from server.vision.backends import LearnedPerception, make
from server.vision.backends.base import PerceptionBackend
from server.vision.learned.config import Role
from server.vision.learned.shipped import ModelRef
from server.viz.snapshot import SceneFeed, SceneUpdate


@dataclass(frozen=True)
class TrialSinks:
    """Where a trial's events go as they happen. Every sink is optional; a trial with none only returns its
    result."""

    record_to: Path | None = None  # events.jsonl, frames and camera.json
    on_event: Callable[[TrialEvent], Awaitable[None] | None] | None = None
    on_scene: Callable[[SceneUpdate], None] | None = None  # one 3-D view update per event

    @property
    def empty(self) -> bool:
        return self.record_to is None and self.on_event is None and self.on_scene is None


def perception_for(name: str, models: Mapping[str, Mapping] | None = None) -> PerceptionBackend:
    """The named backend; the learned one with the models a trial was launched with (the registry's active ones
    then), else the shipped ones."""
    if name == LearnedPerception.name and models:
        return LearnedPerception(models={Role(r): ModelRef.from_dict(dict(d)) for r, d in models.items()})
    return make(name)


async def run_on_session(
    spec: TrialSpec,
    session: RobotSession,
    sinks: TrialSinks = TrialSinks(),
    *,
    cfg: SGTMConfig | None = None,
    perception: PerceptionBackend | None = None,
    cancel: asyncio.Event | None = None,
) -> TrialRun:
    """Run ``spec`` on an open session, fanning each event out to ``sinks``. The caller owns the session."""
    recorder = TrialRecorder(sinks.record_to) if sinks.record_to is not None else None
    feed = SceneFeed() if sinks.on_scene is not None else None

    async def sink(ev: TrialEvent, obs: Observation | None) -> None:
        if recorder is not None:
            await recorder(ev, obs)
        if sinks.on_event is not None:
            done = sinks.on_event(ev)
            if inspect.isawaitable(done):
                await done
        if feed is not None and sinks.on_scene is not None:
            cable = session.truth.cable_points() if session.truth is not None else None
            await feed.send(ev.model_dump(mode="json"), obs, await session.robot.state(), cable, sinks.on_scene)

    try:
        loop = TrialLoop(
            spec,
            session,
            cfg=cfg,
            perception=perception or make(spec.perception),
            sink=None if sinks.empty else sink,
            cancel=cancel,
        )
        return await loop.run()
    finally:
        if recorder is not None:
            recorder.close()


async def run_sim_trial(
    spec: TrialSpec,
    sinks: TrialSinks = TrialSinks(),
    *,
    cfg: SGTMConfig | None = None,
    cancel: asyncio.Event | None = None,
    models: Mapping[str, Mapping] | None = None,
) -> TrialRun:
    """Generate the (tier, seed) start state, run the trial on it and close the simulation; ``models``: the
    learned backend's model files by role, as launched."""
    if spec.backend != "sim":
        raise ValueError(f"run_sim_trial runs on the simulator, not {spec.backend!r}")
    # an unknown backend or a bad model file fails before the start state is built
    perception = await asyncio.to_thread(perception_for, spec.perception, models)
    session = await asyncio.to_thread(build_sim_session, spec)
    try:
        return await run_on_session(spec, session, sinks, cfg=cfg, perception=perception, cancel=cancel)
    finally:
        session.close()


def run_sim_trial_sync(spec: TrialSpec, out: str | None = None) -> dict:
    """Process-pool entry point: one trial, its result as a dict (the spec attached)."""
    run = asyncio.run(run_sim_trial(spec, TrialSinks(record_to=Path(out) if out else None)))
    started = next((e for e in run.events if isinstance(e, TrialStarted)), None)
    row: dict = {"spec": spec.to_dict(), "result": run.result.to_dict()}
    if started is not None and "n_vertices" in started.start_state:
        row["cable_vertices"] = started.start_state["n_vertices"]  # what this process simulated, wherever it ran
    return row
