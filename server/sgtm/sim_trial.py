"""One trial on the simulator: build the start state and backends from a ``TrialSpec`` and run it."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path

from server.robot.sim_session import build_sim_session
from server.sgtm.config import SGTMConfig
from server.sgtm.events import TrialEvent
from server.sgtm.recording import TrialRecorder
from server.sgtm.trial import Sink, TrialLoop, TrialRun, TrialSpec
from server.vision.backends import make
from server.viz.snapshot import SceneFeed, SceneUpdate


async def run_sim_trial(spec: TrialSpec, *, cfg: SGTMConfig | None = None, out: Path | None = None,
                        on_event: Callable[[TrialEvent], None] | None = None,
                        on_scene: Callable[[SceneUpdate], None] | None = None,
                        cancel: asyncio.Event | None = None) -> TrialRun:
    """Generate the (tier, seed) start state, run the trial on it, and optionally record it to ``out``.
    ``on_scene`` receives a 3-D view update after every event."""
    if spec.backend != "sim":
        raise ValueError(f"run_sim_trial runs on the simulator, not {spec.backend!r}")
    perception = make(spec.perception)
    session = await asyncio.to_thread(build_sim_session, spec.tier, spec.seed, knot=spec.knot,
                                      tightness=spec.tightness, position=spec.position,
                                      separation=spec.separation)
    recorder = TrialRecorder(out) if out is not None else None
    feed = SceneFeed(session.robot, session.truth) if on_scene is not None else None

    async def sink(ev: TrialEvent, obs) -> None:
        if recorder is not None:
            await recorder(ev, obs)
        if on_event is not None:
            on_event(ev)
        if feed is not None:
            await feed.send(ev, obs, on_scene)

    try:
        loop = TrialLoop(spec, session, cfg=cfg, perception=perception,
                         sink=sink if (recorder or on_event or feed) else None, cancel=cancel)
        return await loop.run()
    finally:
        session.close()
        if recorder is not None:
            recorder.close()


def run_sim_trial_sync(spec: TrialSpec, out: str | None = None) -> dict:
    """Process-pool entry point: one trial, its result as a dict (the spec attached)."""
    run = asyncio.run(run_sim_trial(spec, out=Path(out) if out else None))
    return {"spec": spec.to_dict(), "result": run.result.to_dict()}


__all__ = ["Sink", "run_sim_trial", "run_sim_trial_sync"]
