"""Alembic migrations build the schema the models describe, on SQLite and PostgreSQL, and round-trip."""

from __future__ import annotations

import asyncio
import sqlite3

from alembic import command
from sqlalchemy import inspect

from server.db.engine import make_engine
from server.db.migrate import alembic_config, current, downgrade, upgrade
from tests.helpers.db import ONLY_SQLITE

TABLES = {
    "users",
    "user_sessions",
    "api_tokens",
    "jobs",
    "batches",
    "trials",
    "trial_events",
    "frames",
    "failure_records",
    "label_sets",
    "images",
    "annotations",
    "models",
}


async def _tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        async with engine.connect() as conn:
            return set(await conn.run_sync(lambda c: inspect(c).get_table_names()))
    finally:
        await engine.dispose()


def test_upgrade_matches_models_and_round_trips(db_url: str) -> None:
    upgrade(db_url)
    assert current(db_url) == "0001"
    assert asyncio.run(_tables(db_url)) >= TABLES
    command.check(alembic_config(db_url))  # raises if the models and the migrations disagree
    downgrade(db_url, "base")
    assert current(db_url) is None
    assert not TABLES & asyncio.run(_tables(db_url))
    upgrade(db_url)
    assert current(db_url) == "0001"


@ONLY_SQLITE
def test_sqlite_runs_in_wal_mode_with_foreign_keys(db_url: str, tmp_path) -> None:
    upgrade(db_url)

    async def pragmas() -> tuple[str, int]:
        engine = make_engine(db_url)
        try:
            async with engine.connect() as conn:
                jm = (await conn.exec_driver_sql("PRAGMA journal_mode")).scalar()
                fk = (await conn.exec_driver_sql("PRAGMA foreign_keys")).scalar()
                return jm, fk
        finally:
            await engine.dispose()

    assert asyncio.run(pragmas()) == ("wal", 1)
    assert sqlite3.connect(tmp_path / "sgtm.db").execute("PRAGMA journal_mode").fetchone()[0] == "wal"
