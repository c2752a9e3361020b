"""The API fixture: the service without its job runner, with users of every role (``tests.helpers.api``)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from tests.helpers.api import Api, make_api, running_app


@pytest.fixture
async def api(tmp_path: Path, db_url: str) -> AsyncIterator[Api]:
    """The service without its job runner (trials stay queued): routes, auth and validation on both databases."""
    async with running_app(tmp_path / "data", db_url, run_jobs=False) as (app, client):
        yield await make_api(app, client)
