"""Notices between processes over PostgreSQL LISTEN/NOTIFY: a publish in one process wakes waiters in another
long before the streams' poll would, never echoes back, survives a dropped connection; credential changes reach
every process."""

from __future__ import annotations

import asyncio
import time

import asyncpg

from server.db.engine import normalise_url
from server.jobs.bus import EventBus
from server.jobs.notify import AUTH, PgBroker, broker_for


async def _woken(bus: EventBus, key: int, seen: int, timeout_s: float = 10.0) -> float:
    t0 = time.perf_counter()
    await bus.wait(key, timeout=timeout_s, seen=seen)
    assert bus.version(key) != seen, "the waiter timed out: no notice arrived"
    return time.perf_counter() - t0


async def test_a_publish_wakes_another_process_waiters_and_credentials_follow(pg_url: str) -> None:
    a_bus, b_bus = EventBus(), EventBus()
    auth_heard: list[float] = []
    a = PgBroker(pg_url, a_bus)
    b = PgBroker(pg_url, b_bus, on_auth=lambda: auth_heard.append(time.perf_counter()))
    await a.start()
    await b.start()
    try:
        assert a.connected and b.connected
        seen = b_bus.version(7)
        waiter = asyncio.create_task(_woken(b_bus, 7, seen))
        await asyncio.sleep(0.05)
        a_bus.publish(7)
        assert await waiter < 2.0  # a notice, not the 10 s timeout standing in for a poll
        await asyncio.sleep(0.3)
        assert a_bus.version(7) == 1  # the publisher's own waiters woke once: its notice did not echo back
        a.send(AUTH, "")
        deadline = time.perf_counter() + 5
        while not auth_heard and time.perf_counter() < deadline:
            await asyncio.sleep(0.02)
        assert auth_heard

        # the database drops b's connection: b reconnects and hears notices again
        conn = await asyncpg.connect(normalise_url(pg_url).replace("postgresql+asyncpg://", "postgresql://"))
        try:
            await conn.execute("SELECT pg_terminate_backend($1)", b._pid)
        finally:
            await conn.close()
        deadline = time.perf_counter() + 20
        seen = b_bus.version(8)
        while b_bus.version(8) == seen and time.perf_counter() < deadline:
            a_bus.publish(8)
            await asyncio.sleep(0.5)
        assert b_bus.version(8) != seen, "b did not hear notices after its connection was dropped"
    finally:
        await a.stop()
        await b.stop()


def test_sqlite_has_no_broker(tmp_path) -> None:
    assert broker_for(f"sqlite:///{tmp_path / 'x.db'}", EventBus()) is None
