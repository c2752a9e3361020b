"""Live notifications between processes over PostgreSQL ``LISTEN/NOTIFY``: a worker's committed trial events
wake the SSE streams of every web process at once, and a revocation clears every process's credential cache.
SQLite has no such channel; there a stream's 1 s poll and the credential cache's TTL bound the delay."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from typing import Any

from server.db.engine import normalise_url
from server.jobs.bus import EventBus

log = logging.getLogger("sgtm.notify")
EVENTS = "sgtm_events"  # payload: the bus key (a trial id, or a training run's key)
AUTH = "sgtm_auth"  # payload: unused; credentials changed
KEEPALIVE_S = 5.0  # a dead connection is noticed within this, then reopened
RECONNECT_S = (0.5, 1.0, 2.0, 5.0)


class PgBroker:
    """One asyncpg connection per process that listens on both channels and sends this process's notices.
    Publishing on the bus sends a NOTIFY after the commit that preceded it; a notice from another process
    publishes on the local bus (and never echoes back)."""

    def __init__(self, url: str, bus: EventBus, on_auth: Callable[[], None] | None = None) -> None:
        self.url = normalise_url(url).replace("postgresql+asyncpg://", "postgresql://", 1)
        self.bus, self.on_auth = bus, on_auth
        self._conn: Any = None
        self._pid: int | None = None
        self._task: asyncio.Task | None = None
        self._ready = asyncio.Event()
        self._outbox: asyncio.Queue[tuple[str, str]] = asyncio.Queue(maxsize=10_000)
        self.received = 0
        self.sent = 0

    @property
    def connected(self) -> bool:
        return self._conn is not None and not self._conn.is_closed()

    async def start(self, timeout_s: float = 10.0) -> None:
        self.bus.outbox = lambda key: self.send(EVENTS, str(key))
        self._task = asyncio.create_task(self._run(), name="pg-broker")
        with contextlib.suppress(TimeoutError):  # it keeps trying; streams poll meanwhile
            async with asyncio.timeout(timeout_s):
                await self._ready.wait()

    async def stop(self) -> None:
        """Bounded: the connection is cut rather than closed politely, so a shutdown never waits on it."""
        self.bus.outbox = None
        conn, self._conn = self._conn, None
        if conn is not None:
            conn.terminate()
        if self._task is not None:
            self._task.cancel()
            await asyncio.wait({self._task}, timeout=3.0)

    def send(self, channel: str, payload: str) -> None:
        """Queue a notice (never blocks the caller; a full queue drops it, and the 1 s poll covers the loss)."""
        with contextlib.suppress(asyncio.QueueFull):
            self._outbox.put_nowait((channel, payload))

    def _heard(self, _conn: Any, pid: int, channel: str, payload: str) -> None:
        if pid == self._pid:
            return
        self.received += 1
        if channel == EVENTS:
            with contextlib.suppress(ValueError):
                self.bus.deliver(int(payload))
        elif channel == AUTH and self.on_auth is not None:
            self.on_auth()

    async def _close(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(conn.close(), 2.0)

    async def _run(self) -> None:
        import asyncpg

        failures = 0
        while True:
            try:
                self._conn = await asyncpg.connect(self.url, timeout=10)
                self._pid = self._conn.get_server_pid()
                for ch in (EVENTS, AUTH):
                    await self._conn.add_listener(ch, self._heard)
                self._ready.set()
                failures = 0
                while True:
                    try:
                        channel, payload = await asyncio.wait_for(self._outbox.get(), KEEPALIVE_S)
                    except TimeoutError:
                        await asyncio.wait_for(self._conn.execute("SELECT 1"), KEEPALIVE_S)
                        continue
                    await asyncio.wait_for(self._conn.execute("SELECT pg_notify($1, $2)", channel, payload), 5.0)
                    self.sent += 1
            except asyncio.CancelledError:
                raise
            except Exception as e:  # the database went away: reconnect, the streams poll meanwhile
                log.warning("notifications: %s; reconnecting", e)
                await self._close()
                await asyncio.sleep(RECONNECT_S[min(failures, len(RECONNECT_S) - 1)])
                failures += 1


def broker_for(db_url: str, bus: EventBus, on_auth: Callable[[], None] | None = None) -> PgBroker | None:
    """The broker where the database can carry notices (PostgreSQL), else None."""
    return PgBroker(db_url, bus, on_auth) if normalise_url(db_url).startswith("postgresql") else None
