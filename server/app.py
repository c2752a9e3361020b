"""The FastAPI app factory: migrations and the first admin on start, the job runner in the lifespan, the API
routers under /api with OpenAPI at /api/docs, the dashboard pages and the 3-D view's relay."""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from sqlalchemy import func, select
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware

from server.api import errors
from server.api.cache import CommitCounter, CredentialCache, ResponseCache
from server.api.headers import SecurityHeaders
from server.api.openapi_errors import document_errors
from server.api.routes import (
    auth,
    batches,
    docs,
    frames,
    health,
    labels,
    metrics,
    models,
    pages,
    training,
    trials,
    users,
    viewer,
)
from server.api.state import Services
from server.api.throttle import LoginThrottle, ThrottlePolicy
from server.api.transport import redact_access_log
from server.api.viewer_tickets import ViewerTickets
from server.config import Settings
from server.db.credentials import hash_password, random_password
from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.db.models import Role, User
from server.jobs.bus import EventBus
from server.jobs.notify import broker_for
from server.jobs.robot_backend import RobotBackend, robot_backend_of
from server.jobs.runner import JobRunner
from server.jobs.worker import shut_down
from server.viz.live import ViewConfig, VizHub

log = logging.getLogger("sgtm")


async def ensure_admin(sm, password: str | None, announce=print) -> str | None:
    """Create ``admin`` on first start. Returns the password when it was generated (printed once, never stored)."""
    async with sm() as s:
        if await s.scalar(select(func.count()).select_from(User)):
            announce(
                "sgtm: accounts exist; to reset the admin password: sgtm db set-password admin "
                "[--data-dir DIR | --database-url URL]"
            )
            return None
        generated = password is None
        pw = password or random_password()
        s.add(User(username="admin", password_hash=hash_password(pw), role=Role.ADMIN, active=True))
        await s.commit()
    if generated:
        announce(f"sgtm: created user 'admin' with password {pw} (shown once; set SGTM_ADMIN_PASSWORD to choose it)")
        return pw
    announce("sgtm: created user 'admin' with the password from SGTM_ADMIN_PASSWORD")
    return None


async def _import_shipped_models(sm, settings: Settings, announce=print) -> None:
    """The models that ship with the package enter the registry on first start (each activated where its role
    has no active model yet). A broken shipped file is reported, and the service starts without it."""
    from server.jobs.model_registry import import_shipped

    try:
        added = await import_shipped(sm, settings.data_dir)
    except (ValueError, KeyError, TypeError, OSError, ImportError) as e:  # a bad manifest or file: named, skipped
        log.warning("shipped models not imported: %s", e)
        return
    for m in added:
        announce(f"sgtm: imported the shipped {m.role} model {m.name!r} (id {m.id}{', active' if m.active else ''})")


def create_app(settings: Settings | None = None, *, robot: RobotBackend | None = None, announce=print) -> FastAPI:
    settings = settings or Settings()
    robot = robot or robot_backend_of(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        settings.trials_dir.mkdir(parents=True, exist_ok=True)
        await upgrade_async(settings.db_url)
        engine = make_engine(settings.db_url)
        commits = CommitCounter()
        sm = make_sessionmaker(engine, on_commit=commits.bump)
        await ensure_admin(sm, settings.admin_password, announce)
        if settings.shipped_models:
            await _import_shipped_models(sm, settings, announce)
        bus = EventBus()
        viz = VizHub(ViewConfig(host=settings.viewer_host)) if settings.viewer and settings.run_jobs else None
        runner = JobRunner(sm, settings, bus, robot, viz) if settings.run_jobs else None
        credentials = CredentialCache()
        broker = broker_for(settings.db_url, bus, on_auth=credentials.clear)
        if broker is not None:
            await broker.start()
        app.state.services = Services(
            settings,
            engine,
            sm,
            bus,
            runner,
            LoginThrottle(
                ThrottlePolicy(
                    free_failures=settings.login_max_failures,
                    backoff_max_s=settings.login_backoff_max_s,
                    window_s=settings.login_window_s,
                    address_failures=settings.login_address_max_failures,
                )
            ),
            commits,
            ResponseCache(commits),
            credentials,
            viz,
            broker=broker,
            tickets=ViewerTickets(ttl_s=settings.viewer_ticket_ttl_s),
        )
        if runner is not None:
            await runner.start()
        gc.freeze()  # the startup objects (models, routes, schemas) never need collecting: shorter GC pauses
        try:
            yield
        finally:
            await shut_down(runner, viz, broker, engine)

    app = FastAPI(
        title="SGTM cable untangling",
        version="0.1.0",
        lifespan=lifespan,
        docs_url=None,  # server/api/routes/docs.py serves both, behind the login unless SGTM_PUBLIC_DOCS
        openapi_url=None,
        redoc_url=None,
        description="Runs SGTM untangling trials (Shivakumar et al., RSS 2022) as persisted jobs on the "
        "simulator or an attached YuMi + PhoXi.",
    )
    errors.install(app)
    document_errors(app)
    for r in (
        auth.router,
        users.router,
        trials.router,
        frames.router,
        metrics.router,
        batches.router,
        labels.router,
        models.router,
        training.router,
        viewer.router,
        health.router,
    ):
        app.include_router(r, prefix="/api")
    app.include_router(docs.router)
    app.include_router(pages.router)
    app.add_exception_handler(pages.LoginRequired, pages.login_redirect)
    app.include_router(viewer.pages)
    # the dashboard's own CSS and vendored scripts: no data, needed by the login page itself
    app.mount("/static", StaticFiles(directory=pages.DASHBOARD / "static"), name="static")
    app.add_middleware(errors.BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(SecurityHeaders)
    if settings.proxy_list:  # outermost: every layer, the throttle and the access log see the real client
        app.add_middleware(ProxyHeadersMiddleware, trusted_hosts=settings.proxy_list)
    redact_access_log()
    return app
