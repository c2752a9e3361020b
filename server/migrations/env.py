"""Alembic environment: async engines for SQLite and PostgreSQL, batch mode for SQLite's limited ALTER."""

from __future__ import annotations

import asyncio

from alembic import context
from sqlalchemy.engine import Connection

from server.db import models  # noqa: F401 - registers the tables on the metadata
from server.db.base import Base
from server.db.engine import make_engine

config = context.config
MIGRATION_LOCK = 7_417_001  # the advisory lock key that serialises migrations on PostgreSQL
target_metadata = Base.metadata


def _configure(connection: Connection | None = None, **kw) -> None:
    context.configure(connection=connection, target_metadata=target_metadata, render_as_batch=True,
                      compare_type=True, **kw)


def run_offline() -> None:
    _configure(url=config.get_main_option("sqlalchemy.url"), literal_binds=True)
    with context.begin_transaction():
        context.run_migrations()


def _run_sync(connection: Connection) -> None:
    _configure(connection)
    with context.begin_transaction():
        context.run_migrations()


async def run_online() -> None:
    url = config.get_main_option("sqlalchemy.url")
    if url is None:
        raise RuntimeError("alembic's config names no sqlalchemy.url")
    engine = make_engine(url)
    try:
        async with engine.connect() as conn:
            if conn.dialect.name == "sqlite":
                # SQLite's batch mode rebuilds a table by dropping it; with foreign keys enforced that drop would
                # cascade to the rows that reference it. The pragma only takes effect outside a transaction.
                await conn.exec_driver_sql("PRAGMA foreign_keys=OFF")
                await conn.commit()
            if conn.dialect.name == "postgresql":
                # Services and workers all migrate on start, and replicas start together: one at a time. The lock
                # lives in the transaction the migrations then run in (Alembic joins it), so the commit frees it.
                await conn.exec_driver_sql(f"SELECT pg_advisory_xact_lock({MIGRATION_LOCK})")
                await conn.run_sync(_run_sync)
                await conn.commit()
            else:
                await conn.run_sync(_run_sync)
            if conn.dialect.name == "sqlite":
                await conn.exec_driver_sql("PRAGMA foreign_keys=ON")
                await conn.commit()
    finally:
        await engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    asyncio.run(run_online())
