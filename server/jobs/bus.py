"""In-process notification that a trial has new events, so live streams wake at once instead of polling."""

from __future__ import annotations

import asyncio
import contextlib
from collections import defaultdict


class EventBus:
    def __init__(self) -> None:
        self._waiters: dict[int, set[asyncio.Event]] = defaultdict(set)

    def publish(self, trial_id: int) -> None:
        for ev in self._waiters.get(trial_id, ()):
            ev.set()

    async def wait(self, trial_id: int, timeout: float) -> None:
        """Return when the trial publishes or after ``timeout`` (a worker in another process cannot publish)."""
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
