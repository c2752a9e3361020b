"""Scratch PostgreSQL databases beside a given one, for the tests and for ``sgtm bench api`` (which must never
fill a lab's real database)."""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

from server.db.engine import normalise_url


async def _admin(url: str, sql: str) -> None:
    import asyncpg

    conn = await asyncpg.connect(normalise_url(url).replace("postgresql+asyncpg", "postgresql"), timeout=10)
    try:
        await conn.execute(sql)
    finally:
        await conn.close()


def _with_database(url: str, name: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).set(database=name).render_as_string(hide_password=False)


@contextmanager
def scratch_database(url: str, prefix: str = "sgtm_scratch") -> Iterator[str]:
    """A new, empty database on the server of ``url``, dropped afterwards (OSError if the server is down)."""
    name = f"{prefix}_{uuid.uuid4().hex[:12]}"
    asyncio.run(_admin(url, f'CREATE DATABASE "{name}"'))
    try:
        yield _with_database(url, name)
    finally:
        asyncio.run(_admin(url, f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
