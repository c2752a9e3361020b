"""A worker process the runner starts for CPU-bound work (a simulated trial, a label set's frames), so the
service's event loop stays free. The child sends messages over a pipe and watches a cancel event; it exits when
its parent dies, so a killed service leaves nothing running."""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import signal
import threading
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from multiprocessing.connection import Connection
from typing import Any, Protocol

Message = tuple[str, Any]  # (kind, payload); every child sends ("error", text) if it fails


def watch_parent(cancel: Any, on_cancel: Callable[[], object]) -> None:
    """In the child: a thread that calls ``on_cancel`` when the parent sets ``cancel``, and ends the process at
    once if the parent is gone."""
    parent = os.getppid()

    def watch() -> None:
        while not cancel.wait(0.5):
            if os.getppid() != parent:
                os._exit(3)
        on_cancel()

    threading.Thread(target=watch, daemon=True, name="cancel-watch").start()


@contextlib.contextmanager
def child_work(conn: Connection, cancel: Any, nice: int, watch: bool = True) -> Iterator[threading.Event]:
    """In the child, around its work: Ctrl-C is left to the parent, the priority lowered by ``nice``, and the
    event yielded is set when the parent cancels (``watch=False``: the work calls ``watch_parent`` itself, e.g.
    from its event loop). A failure is reported to the parent, a broken pipe (the parent is gone) ends the
    process, and the pipe is closed at the end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if nice:
        os.nice(nice)
    stop = threading.Event()
    if watch:
        watch_parent(cancel, stop.set)
    try:
        yield stop
    except BrokenPipeError:
        os._exit(3)
    except BaseException as e:  # reported to the parent, which marks the job failed with this message
        report_error(conn, e)
    finally:
        conn.close()


class ChildProcess:
    """Parent-side handle: start ``target(*args, conn, cancel)`` in a spawned process, read its messages without
    blocking the loop, cancel, kill."""

    def __init__(self, target: Callable[..., None], args: tuple[Any, ...], name: str) -> None:
        ctx = mp.get_context("spawn")  # never fork a process that runs an event loop and threads
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._cancel = ctx.Event()
        self.process = ctx.Process(target=target, args=(*args, child_conn, self._cancel), name=name, daemon=True)
        self.process.start()
        child_conn.close()

    def alive(self) -> bool:
        return self.process.is_alive()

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

        threading.Thread(target=reader, daemon=True, name=f"{self.process.name}-pipe").start()
        while (msg := await queue.get()) is not None:
            yield msg

    async def join(self) -> int | None:
        await asyncio.to_thread(self.process.join)
        self._conn.close()
        return self.process.exitcode


def report_error(conn: Connection, e: BaseException) -> None:
    """In the child: tell the parent why it failed (the job is marked failed with this message)."""
    with contextlib.suppress(OSError):
        conn.send(("error", f"{type(e).__name__}: {e}"))


class Supervised(Protocol):
    """What ``supervise`` drives: a local ``ChildProcess``, or a trial's Ray task (``server/jobs/ray_trial.py``)."""

    def alive(self) -> bool: ...
    def cancel(self) -> None: ...
    def kill(self) -> None: ...
    def messages(self) -> AsyncIterator[Message]: ...
    async def join(self) -> int | None: ...


async def supervise(
    proc: Supervised,
    cancel: asyncio.Event,
    grace_s: float,
    handle: Callable[[str, Any], Awaitable[None]],
) -> int | None:
    """Pass every message of the child to ``handle`` until it exits, and return its exit code. A cancel is passed
    on, and the child killed if it has not stopped ``grace_s`` later; if this task is cancelled (service
    shutdown) or ``handle`` fails, the child is killed so no work runs unwatched."""

    async def on_cancel() -> None:
        await cancel.wait()
        proc.cancel()
        await asyncio.sleep(grace_s)
        proc.kill()

    canceller = asyncio.create_task(on_cancel())
    try:
        async for kind, payload in proc.messages():
            await handle(kind, payload)
        return await proc.join()
    except asyncio.CancelledError:
        proc.kill()
        raise
    finally:
        canceller.cancel()
        if proc.alive():
            proc.kill()
            with contextlib.suppress(Exception):
                await proc.join()
