"""Alembic migrations build the schema the models describe, on SQLite and PostgreSQL, and round-trip."""

from __future__ import annotations

import asyncio
import json
import sqlite3

from alembic import command
from sqlalchemy import inspect

from server.db.engine import make_engine
from server.db.migrate import alembic_config, current, downgrade, head, upgrade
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
    "models",
}
HEAD = "0006"  # usernames unique without case: this test names the head so a new revision is noticed


async def _tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        async with engine.connect() as conn:
            return set(await conn.run_sync(lambda c: inspect(c).get_table_names()))
    finally:
        await engine.dispose()


def test_upgrade_matches_models_and_round_trips(db_url: str) -> None:
    upgrade(db_url)
    assert current(db_url) == HEAD == head()
    assert asyncio.run(_tables(db_url)) >= TABLES
    command.check(alembic_config(db_url))  # raises if the models and the migrations disagree
    downgrade(db_url, "base")
    assert current(db_url) is None
    assert not TABLES & asyncio.run(_tables(db_url))
    upgrade(db_url)
    assert current(db_url) == HEAD


async def _sql(url: str, *statements: str) -> list[tuple]:
    engine = make_engine(url)
    try:
        async with engine.begin() as conn:
            rows: list[tuple] = []
            for st in statements:
                res = await conn.exec_driver_sql(st)
                if res.returns_rows:
                    rows = [tuple(r) for r in res.fetchall()]
            return rows
    finally:
        await engine.dispose()


def test_0002_keeps_existing_label_sets_and_images(db_url: str) -> None:
    """Rows written under 0001 survive the move to one document per image, as unlabelled images of a set with no source,
    and the job table accepts label-set generation afterwards (and refuses it again after a downgrade)."""
    upgrade(db_url, "0001")
    asyncio.run(
        _sql(
            db_url,
            "INSERT INTO label_sets (id, name, description, created_at) VALUES (1, 'old', '', CURRENT_TIMESTAMP)",
            "INSERT INTO images (id, label_set_id, path, width, height, split, created_at)"
            " VALUES (1, 1, 'x.png', 64, 48, 'train', CURRENT_TIMESTAMP)",
        )
    )
    upgrade(db_url)
    rows = asyncio.run(
        _sql(
            db_url,
            "INSERT INTO jobs (kind, status, priority, params, attempt, max_attempts, cancel_requested, created_at)"
            " VALUES ('label_set', 'queued', 0, '{}', 0, 1, false, CURRENT_TIMESTAMP)",
            "SELECT s.source, i.status, i.version, i.annotation"
            " FROM label_sets s JOIN images i ON i.label_set_id = s.id",
        )
    )
    assert [(json.loads(r[0]) if isinstance(r[0], str) else r[0], *r[1:]) for r in rows] == [
        ({}, "unlabelled", 1, None)
    ]
    downgrade(db_url, "0001")
    assert asyncio.run(_sql(db_url, "SELECT count(*) FROM jobs WHERE kind = 'label_set'")) == [(0,)]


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


def test_processes_that_migrate_at_once_take_turns_on_postgresql(pg_url: str) -> None:
    """Replicas of a worker start together and each migrates on start: without the advisory lock two of four
    concurrent upgrades failed creating the same tables."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "server.cli", "db", "upgrade", "--database-url", pg_url]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(4)]
    outs = [p.communicate(timeout=180)[0] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, outs
    assert current(pg_url) == HEAD


def test_0006_names_usernames_that_differ_only_in_case(db_url: str) -> None:
    import pytest

    upgrade(db_url, "0005")
    asyncio.run(
        _sql(
            db_url,
            "INSERT INTO users (username, password_hash, role, active, created_at)"
            " VALUES ('Lab', 'x', 'viewer', true, CURRENT_TIMESTAMP), ('lab', 'x', 'viewer', true, CURRENT_TIMESTAMP)",
        )
    )
    with pytest.raises(RuntimeError, match=r"renamed.*: lab"):
        upgrade(db_url)
    asyncio.run(_sql(db_url, "UPDATE users SET username = 'lab2' WHERE username = 'lab'"))
    upgrade(db_url)
    assert current(db_url) == HEAD
