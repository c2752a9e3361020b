"""Engines for the two supported databases: SQLite (WAL, foreign keys, busy timeout) by default, PostgreSQL by
URL."""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import event
from sqlalchemy.engine import make_url
from sqlalchemy.ext.asyncio import AsyncEngine, async_sessionmaker, create_async_engine
from sqlalchemy.orm import Session

SUPPORTED = ("sqlite+aiosqlite", "postgresql+asyncpg")


def normalise_url(url: str) -> str:
    """Accept the plain ``sqlite:///`` and ``postgresql://`` spellings and give them their async drivers."""
    u = make_url(url)
    if u.drivername in ("sqlite", "sqlite+pysqlite"):
        u = u.set(drivername="sqlite+aiosqlite")
    elif u.drivername in ("postgresql", "postgres", "postgresql+psycopg", "postgresql+psycopg2"):
        u = u.set(drivername="postgresql+asyncpg")
    if u.drivername not in SUPPORTED:
        raise ValueError(f"unsupported database URL scheme {u.drivername!r}: use sqlite:/// or postgresql://")
    return u.render_as_string(hide_password=False)


def make_engine(url: str, **kw) -> AsyncEngine:
    url = normalise_url(url)
    if url.startswith("sqlite"):
        engine = create_async_engine(url, connect_args={"timeout": 30}, **kw)

        @event.listens_for(engine.sync_engine, "connect")
        def _pragmas(dbapi_conn, _record) -> None:
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute("PRAGMA synchronous=NORMAL")  # durable across process crashes in WAL mode
            cur.close()

        return engine
    return create_async_engine(url, pool_size=10, max_overflow=20, pool_pre_ping=True, **kw)


def make_sessionmaker(engine: AsyncEngine, on_commit: Callable[[Session], None] | None = None) -> async_sessionmaker:
    """Sessions that keep loaded attributes after commit; ``on_commit`` runs after each commit of these sessions
    only (a per-factory Session subclass carries the listener)."""
    if on_commit is None:
        return async_sessionmaker(engine, expire_on_commit=False)
    cls = type("TrackedSession", (Session,), {})
    event.listen(cls, "after_commit", on_commit)
    return async_sessionmaker(engine, expire_on_commit=False, sync_session_class=cls)


def is_sqlite(engine: AsyncEngine) -> bool:
    return engine.dialect.name == "sqlite"
