"""Alembic migrations, applied programmatically (on service start and by ``sgtm db upgrade``)."""

from __future__ import annotations

import asyncio
from pathlib import Path

from alembic import command
from alembic.config import Config

from server.db.engine import normalise_url

MIGRATIONS = Path(__file__).resolve().parents[1] / "migrations"  # package data: a wheel ships it


def alembic_config(url: str) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", normalise_url(url).replace("%", "%%"))
    cfg.set_main_option("file_template", "%%(year)d-%%(month).2d-%%(day).2d_%%(rev)s_%%(slug)s")
    return cfg


def head() -> str:
    """The newest revision the shipped migrations reach."""
    from alembic.script import ScriptDirectory

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    rev = ScriptDirectory.from_config(cfg).get_current_head()
    if rev is None:
        raise RuntimeError(f"no migrations in {MIGRATIONS}")
    return rev


def upgrade(url: str, revision: str = "head") -> None:
    """Bring the database to ``revision``. Blocking; from async code use ``upgrade_async``."""
    command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str) -> None:
    command.downgrade(alembic_config(url), revision)


def current(url: str) -> str | None:
    """The database's revision (None before the first migration)."""
    from alembic.runtime.migration import MigrationContext
    from sqlalchemy import create_engine

    sync_url = normalise_url(url).replace("+aiosqlite", "").replace("+asyncpg", "+psycopg")
    if "+psycopg" in sync_url:  # no sync PostgreSQL driver is installed; ask through the async engine
        return asyncio.run(_current_async(url))
    engine = create_engine(sync_url)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        engine.dispose()


async def _current_async(url: str) -> str | None:
    from alembic.runtime.migration import MigrationContext

    from server.db.engine import make_engine

    engine = make_engine(url)
    try:
        async with engine.connect() as conn:
            return await conn.run_sync(lambda c: MigrationContext.configure(c).get_current_revision())
    finally:
        await engine.dispose()


async def upgrade_async(url: str, revision: str = "head") -> None:
    """Run the migration on a worker thread: Alembic's async env starts its own event loop."""
    await asyncio.to_thread(upgrade, url, revision)
