"""``sgtm worker``: the job runner without the web server. Any number of workers share one PostgreSQL database
(claims with SKIP LOCKED, heartbeats, crash recovery); only a worker with the robot takes robot trials, and the
database allows one running robot trial at a time across all of them."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
from collections.abc import Callable

from sqlalchemy.ext.asyncio import AsyncEngine

from server.config import Settings
from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.jobs.bus import EventBus
from server.jobs.notify import PgBroker, broker_for
from server.jobs.robot_backend import RobotBackend, robot_backend_of
from server.jobs.runner import JobRunner
from server.viz.live import ViewConfig, VizHub

log = logging.getLogger("sgtm.worker")
ALIVE_EVERY_S = 10.0


async def shut_down(runner: JobRunner | None, viz: VizHub | None, broker: PgBroker | None, engine: AsyncEngine) -> None:
    """A process's orderly end, web or worker: the runner's jobs, then the 3-D views, the notices, the database."""
    if runner is not None:
        await runner.stop()
    if viz is not None:
        await asyncio.to_thread(viz.close_all)
    if broker is not None:
        await broker.stop()
    await engine.dispose()


async def _keep_alive(runner: JobRunner, settings: Settings) -> None:
    """Touch ``worker_alive_file`` while the runner's loops run: a container health check reads its age."""
    path = settings.worker_alive_file
    if path is None:
        return
    while True:
        if runner.started:
            with contextlib.suppress(OSError):
                path.touch()
        await asyncio.sleep(ALIVE_EVERY_S)


async def run_worker(
    settings: Settings,
    *,
    robot: RobotBackend | None = None,
    stop: asyncio.Event | None = None,
    announce: Callable[[str], None] = print,
) -> None:
    """Run jobs until ``stop`` is set or the process gets SIGTERM or SIGINT, then shut the runner down as the
    service does (simulated trials are left to crash recovery, a robot trial is stopped safely)."""
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    settings.trials_dir.mkdir(parents=True, exist_ok=True)
    await upgrade_async(settings.db_url)
    engine = make_engine(settings.db_url)
    sm = make_sessionmaker(engine)
    if robot is None and "robot" in settings.job_kinds:
        robot = robot_backend_of(settings)
    kinds = ",".join(settings.job_kinds)
    if "robot" in settings.job_kinds and robot is None:
        announce("sgtm worker: no robot attached (no --robot-config): robot trials it claims fail with the reason")
    viz = VizHub(ViewConfig(host=settings.viewer_host)) if settings.viewer else None
    bus = EventBus()
    broker = broker_for(settings.db_url, bus)  # the web processes hear this worker's events at once
    if broker is not None:
        await broker.start()
    runner = JobRunner(sm, settings, bus, robot, viz)
    stop = stop or asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):  # not on the main thread (tests)
            loop.add_signal_handler(sig, stop.set)
    await runner.start()
    announce(f"sgtm worker {runner.worker_id}: taking {kinds}, {settings.workers} simulation slots")
    alive = asyncio.create_task(_keep_alive(runner, settings), name="worker-alive")
    try:
        await stop.wait()
    finally:
        alive.cancel()
        announce(f"sgtm worker {runner.worker_id}: stopping")
        await shut_down(runner, viz, broker, engine)
