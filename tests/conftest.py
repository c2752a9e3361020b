"""Shared fixtures: a fresh database per test on SQLite and on the real PostgreSQL (``SGTM_TEST_PG_URL``), and a
real ``sgtm serve`` process per module."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from server.testing.live_server import LiveServer, start
from server.testing.postgres import scratch_database

PG_URL = os.environ.get("SGTM_TEST_PG_URL", "postgresql://postgres:postgres@127.0.0.1:5432/test")
_START_STATES = "SGTM_START_STATE_CACHE"
# The suite's trials (the service, workers, Ray, the CLI) test plumbing, not knot physics: they run on a coarser
# cable, which halves their physics. The physics, perception and primitive tests build their worlds at the default.
_TRIAL_CABLE = ("SGTM_SIM_CABLE_VERTICES", "101")


def pytest_configure(config: pytest.Config) -> None:
    """One start-state cache for the whole run, fresh each run: the suite's trials share their start states (the
    xdist workers and the service processes they start inherit the folder), and no state outlives the run."""
    if hasattr(config, "workerinput"):
        return
    os.environ.setdefault(*_TRIAL_CABLE)
    if _START_STATES not in os.environ:
        where = tempfile.mkdtemp(prefix="sgtm-start-states-")
        os.environ[_START_STATES] = config._sgtm_start_states = where  # type: ignore[attr-defined]


def pytest_unconfigure(config: pytest.Config) -> None:
    if where := getattr(config, "_sgtm_start_states", None):
        shutil.rmtree(where, ignore_errors=True)
        os.environ.pop(_START_STATES, None)


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A new, empty PostgreSQL database, dropped afterwards."""
    try:
        with scratch_database(PG_URL, "sgtm_test") as url:
            yield url
    except OSError as e:
        pytest.fail(
            f"PostgreSQL at {PG_URL} is not reachable ({e}); start it (see docs/testing.md) or set SGTM_TEST_PG_URL"
        )


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """Each database test runs on both supported databases (``tests.helpers.db.ONLY_SQLITE`` narrows it)."""
    if request.param == "sqlite":
        return f"sqlite+aiosqlite:///{tmp_path / 'sgtm.db'}"
    return request.getfixturevalue("pg_url")


@pytest.fixture(scope="module")
def server(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A real ``sgtm serve`` process on SQLite, shared by the module's tests; a module sets
    ``LIVE_SERVER_WORKERS`` for more trial workers than one."""
    workers = getattr(request.module, "LIVE_SERVER_WORKERS", 1)
    s = start(tmp_path_factory.mktemp("live") / "data", workers=workers)
    yield s
    s.stop()
