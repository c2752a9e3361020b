"""``sgtm bench events``: the delay from a worker's commit of a trial event to its arrival at a client of
another process's SSE stream, on PostgreSQL (LISTEN/NOTIFY) and on SQLite (the streams' 1 s poll). This process
plays the worker: it claims a queued trial from a real ``sgtm serve --no-runner`` and commits events at a steady
rate through the runner's own ingest and notifier, while a stream client reads them from the server."""

from __future__ import annotations

import asyncio
import contextlib
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from server.bench.api import percentile
from server.db.engine import make_engine, make_sessionmaker
from server.db.models import JobKind
from server.jobs import store
from server.jobs.bus import EventBus
from server.jobs.ingest import TrialIngest
from server.jobs.notify import broker_for
from server.testing.live_server import start
from server.testing.postgres import scratch_database

Progress = Callable[[str], None]


async def _measure(url: str, db_url: str, data: Path, events: int, rate_hz: float, say: Progress) -> list[float]:
    h = {}
    async with httpx.AsyncClient(base_url=url, timeout=30) as c:
        from server.testing.live_server import ADMIN_PASSWORD

        r = await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        h = {"X-CSRF-Token": r.json()["csrf_token"]}
        trial = (await c.post("/api/trials", json={"tier": 0, "seed": 0, "time_cap_s": 60}, headers=h)).json()["id"]
        engine = make_engine(db_url)
        sm = make_sessionmaker(engine)
        bus = EventBus()
        broker = broker_for(db_url, bus)
        if broker is not None:
            await broker.start()
        try:
            job = await store.claim(sm, JobKind.SIM_TRIAL, store.worker_id("bench"))
            assert job is not None, "the queued trial was not claimable"
            ingest = TrialIngest(sm, bus, data, trial, 1)
            sent: dict[int, float] = {}
            got: dict[int, float] = {}

            async def read() -> None:
                async with c.stream("GET", f"/api/trials/{trial}/events", headers={"Accept": "text/event-stream"}) as s:
                    async for line in s.aiter_lines():
                        if line.startswith("data: ") and '"seq":' in line:
                            seq = int(line.split('"seq":', 1)[1].split(",", 1)[0])
                            got[seq] = time.perf_counter()
                            if len(got) >= events:
                                return

            reader = asyncio.create_task(read())
            await asyncio.sleep(1.0)  # the stream is open and idle, as a watching browser's is
            for seq in range(events):
                t0 = time.perf_counter()
                await ingest.event({"type": "service", "seq": seq, "t": float(seq), "message": "bench"})
                sent[seq] = time.perf_counter()  # committed
                if seq % 50 == 0:
                    say(f"event {seq}/{events}")
                await asyncio.sleep(max(0.0, 1.0 / rate_hz - (time.perf_counter() - t0)))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(reader, 30)
            return [got[k] - sent[k] for k in sent if k in got]
        finally:
            if broker is not None:
                await broker.stop()
            await engine.dispose()


def run(
    pg_url: str | None, events: int = 200, rate_hz: float = 10.0, progress: Progress | None = None
) -> dict[str, Any]:
    """Delays on each database available: SQLite always, PostgreSQL when ``pg_url`` is given."""
    if events < 1 or rate_hz <= 0:
        raise ValueError("--events must be at least 1 and --rate positive")
    say = progress or (lambda _m: None)
    out: dict[str, Any] = {"events": events, "rate_hz": rate_hz}
    targets: list[tuple[str, str | None]] = [("sqlite", None)] + ([("postgresql", pg_url)] if pg_url else [])
    for name, base in targets:
        with contextlib.ExitStack() as stack:
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="sgtm-bench-events-")))
            db_url = stack.enter_context(scratch_database(base)) if base else f"sqlite:///{tmp / 'data' / 'sgtm.db'}"
            say(f"{name}: starting sgtm serve --no-runner")
            srv = start(tmp / "data", database_url=db_url if base else None, extra_args=("--no-runner",))
            stack.callback(srv.stop)
            delays = asyncio.run(_measure(srv.url, db_url, tmp / "data", events, rate_hz, say))
        ms = [d * 1e3 for d in delays]
        out[name] = {
            "received": len(ms),
            "p50_ms": round(statistics.median(ms), 1) if ms else None,
            "p99_ms": round(percentile(ms, 0.99), 1) if ms else None,
            "max_ms": round(max(ms), 1) if ms else None,
        }
    return out


def describe(fig: dict[str, Any]) -> list[str]:
    lines = [f"{fig['events']} events at {fig['rate_hz']:g} Hz, commit in this process -> SSE client of the server"]
    for name in ("sqlite", "postgresql"):
        if name in fig:
            f = fig[name]
            lines.append(
                f"{name:10s} received {f['received']}/{fig['events']}: p50 {f['p50_ms']} ms, p99 {f['p99_ms']} ms, "
                f"max {f['max_ms']} ms"
            )
    return lines
