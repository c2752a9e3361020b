"""A simulated trial in its own process: the API's event loop stays free while physics and rendering run.

The child records the trial to its attempt directory (events.jsonl, frames) and sends every event to the parent
over a pipe as it happens; the parent commits them. Cancel arrives as a multiprocessing event; the child also
exits when its parent dies (so a killed service leaves no orphaned simulations).
"""

from __future__ import annotations

import asyncio
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from server.jobs.child_process import ChildProcess, child_work, watch_parent

# messages: ("event", event dict) | ("scene", 3-D view update) | ("error", text)


def _child(spec: dict, out_dir: str, nice: int, scene: bool, conn: Connection, cancel: Any) -> None:
    with child_work(conn, cancel, nice, watch=False):  # Ctrl-C and the nice first, then the imports
        from server.core import TrialSpec
        from server.jobs.composition import TrialSinks, run_sim_trial
        from server.jobs.launch import PERCEPTION_MODELS

        async def main() -> None:
            stop = asyncio.Event()
            loop = asyncio.get_running_loop()
            watch_parent(cancel, lambda: loop.call_soon_threadsafe(stop.set))  # the cancel reaches the trial's loop
            sinks = TrialSinks(
                record_to=Path(out_dir),
                on_event=lambda ev: conn.send(("event", ev.model_dump(mode="json"))),
                on_scene=(lambda up: conn.send(("scene", up))) if scene else None,
            )
            models = spec.pop(PERCEPTION_MODELS, None)
            await run_sim_trial(TrialSpec(**spec), sinks, cancel=stop, models=models)

        asyncio.run(main())


class TrialProcess(ChildProcess):
    """The trial's child process."""

    def __init__(self, spec: dict, out_dir: Path, nice: int = 10, scene: bool = False) -> None:
        super().__init__(_child, (spec, str(out_dir), nice, scene), name="sgtm-sim-trial")
