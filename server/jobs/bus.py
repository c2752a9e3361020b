"""Notification that a trial has new events, so live streams wake at once instead of polling: in process, and
through ``outbox`` to other processes (``server.jobs.notify`` on PostgreSQL)."""

from __future__ import annotations

import asyncio
import contextlib
from collections import defaultdict
from collections.abc import Callable


class EventBus:
    def __init__(self) -> None:
        self._waiters: dict[int, set[asyncio.Event]] = defaultdict(set)
        self._versions: dict[int, int] = defaultdict(int)
        self.outbox: Callable[[int], None] | None = None  # sends each publish to the other processes

    def publish(self, trial_id: int) -> None:
        """Call after the commit of what is announced: local waiters wake, and so do other processes'."""
        self.deliver(trial_id)
        if self.outbox is not None:
            self.outbox(trial_id)

    def deliver(self, trial_id: int) -> None:
        """Wake this process's waiters (for a notice that came from another process)."""
        self._versions[trial_id] += 1
        for ev in self._waiters.get(trial_id, ()):
            ev.set()

    def version(self, trial_id: int) -> int:
        """How many times the trial has published: read it before a query, pass it to ``wait``."""
        return self._versions.get(trial_id, 0)

    async def wait(self, trial_id: int, timeout: float, seen: int | None = None) -> None:
        """Return when the trial publishes or after ``timeout`` (a worker in another process cannot publish).
        With ``seen`` (a ``version`` read earlier), return at once if it has published since: a commit that
        lands between a reader's query and its wait is not missed."""
        if seen is not None and self.version(trial_id) != seen:
            return
        ev = asyncio.Event()
        self._waiters[trial_id].add(ev)
        try:
            with contextlib.suppress(TimeoutError):  # the timeout is the poll for other processes' writes
                async with asyncio.timeout(timeout):
                    await ev.wait()
        finally:
            self._waiters[trial_id].discard(ev)
            if not self._waiters[trial_id]:
                self._waiters.pop(trial_id, None)
