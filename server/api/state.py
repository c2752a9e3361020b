"""What the running service holds: settings, the database, the event bus, the job runner, the login throttle,
the live 3-D views."""

from __future__ import annotations

from dataclasses import dataclass, field

from sqlalchemy.ext.asyncio import AsyncEngine, async_sessionmaker

from server.api.cache import CommitCounter, CredentialCache, ResponseCache
from server.api.throttle import LoginThrottle
from server.api.viewer_tickets import ViewerTickets
from server.config import Settings
from server.jobs.bus import EventBus
from server.jobs.notify import AUTH, PgBroker
from server.jobs.runner import JobRunner
from server.viz.live import VizHub


@dataclass
class Services:
    settings: Settings
    engine: AsyncEngine
    sm: async_sessionmaker
    bus: EventBus
    runner: JobRunner | None
    throttle: LoginThrottle
    commits: CommitCounter
    responses: ResponseCache
    credentials: CredentialCache
    viz: VizHub | None = None
    tickets: ViewerTickets = field(default_factory=ViewerTickets)
    broker: PgBroker | None = None  # notices between processes (PostgreSQL)

    def credentials_changed(self) -> None:
        """After a commit that revokes or changes access: every process's cached credentials are dropped."""
        self.credentials.clear()
        if self.broker is not None:
            self.broker.send(AUTH, "")
