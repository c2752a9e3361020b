"""A simulated trial in its own process: the API's event loop stays free while physics and rendering run.

The child records the trial to its attempt directory (events.jsonl, frames) and sends every event to the parent
over a pipe as it happens; the parent commits them. Cancel arrives as a multiprocessing event; the child also
exits when its parent dies (so a killed service leaves no orphaned simulations).
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import signal
import threading
from collections.abc import AsyncIterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

Message = tuple[str, Any]  # ("event", event dict) | ("scene", 3-D view update) | ("error", text)


def _child(spec: dict, out_dir: str, conn: Connection, cancel, nice: int, scene: bool) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the service, which decides
    if nice:
        os.nice(nice)
    parent = os.getppid()

    from server.core import TrialSpec
    from server.jobs.composition import TrialSinks, run_sim_trial

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()

        def watch() -> None:
            while not cancel.wait(0.5):
                if os.getppid() != parent:
                    os._exit(3)
            loop.call_soon_threadsafe(stop.set)

        threading.Thread(target=watch, daemon=True, name="cancel-watch").start()
        sinks = TrialSinks(
            record_to=Path(out_dir),
            on_event=lambda ev: conn.send(("event", ev.model_dump(mode="json"))),
            on_scene=(lambda up: conn.send(("scene", up))) if scene else None,
        )
        await run_sim_trial(TrialSpec(**spec), sinks, cancel=stop)

    try:
        asyncio.run(main())
    except BrokenPipeError:
        os._exit(3)
    except BaseException as e:  # reported to the parent, which marks the job failed with this message
        with contextlib.suppress(OSError):
            conn.send(("error", f"{type(e).__name__}: {e}"))
    finally:
        conn.close()


class TrialProcess:
    """Parent-side handle: start the child, read its messages without blocking the loop, cancel, kill."""

    def __init__(self, spec: dict, out_dir: Path, nice: int = 10, scene: bool = False) -> None:
        ctx = mp.get_context("spawn")  # never fork a process that runs an event loop and threads
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._cancel = ctx.Event()
        self.process = ctx.Process(
            target=_child,
            args=(spec, str(out_dir), child_conn, self._cancel, nice, scene),
            name="sgtm-sim-trial",
            daemon=True,
        )
        self.process.start()
        child_conn.close()

    def cancel(self) -> None:
        self._cancel.set()

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()

    async def messages(self) -> AsyncIterator[Message]:
        """Messages until the child closes its end of the pipe. A thread does the blocking reads: a large
        message from a low-priority child can take a while to arrive whole, and the event loop must not wait."""
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[Message | None] = asyncio.Queue()

        def reader() -> None:
            try:
                with contextlib.suppress(EOFError, OSError):  # the child closed its end: no more messages
                    while True:
                        msg = self._conn.recv()
                        loop.call_soon_threadsafe(queue.put_nowait, msg)
            finally:
                with contextlib.suppress(RuntimeError):  # the loop is gone (shutdown)
                    loop.call_soon_threadsafe(queue.put_nowait, None)

        threading.Thread(target=reader, daemon=True, name="trial-pipe").start()
        while (msg := await queue.get()) is not None:
            yield msg

    async def join(self) -> int | None:
        await asyncio.to_thread(self.process.join)
        self._conn.close()
        return self.process.exitcode
