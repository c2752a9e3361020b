"""`sgtm serve`, `sgtm db ...` and `sgtm bench api` as a user runs them: clear one-line errors, migrations on
both databases, password reset, and a short API benchmark."""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys

import pytest
from sqlalchemy import select

from server.db.credentials import verify_password
from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import head
from server.db.models import User

SGTM = [sys.executable, "-m", "server.cli"]


def run(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*SGTM, *args], capture_output=True, text=True, timeout=300, **kw)


def test_serve_rejects_bad_settings_in_one_line(tmp_path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        cases = [
            (["--port", str(busy)], "in use"),
            (["--port", "70000"], "--port"),
            (["--database-url", "mysql://x/y"], "--database-url"),
            (["--workers", "0"], "--workers"),
            (["--data-dir", "/proc/forbidden"], "--data-dir"),
        ]
        for args, needle in cases:
            res = (
                run("serve", "--data-dir", str(tmp_path / "d"), *args)
                if "--data-dir" not in args
                else run("serve", *args)
            )
            assert res.returncode == 2, (args, res.stderr)
            assert needle in res.stderr and "Traceback" not in res.stderr, res.stderr
            assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("db", ["sqlite", "postgresql"])
def test_db_upgrade_and_set_password(tmp_path, request, db) -> None:
    where = ["--data-dir", str(tmp_path / "d")]
    if db == "postgresql":
        where = ["--database-url", request.getfixturevalue("pg_url")]
    res = run("db", "upgrade", *where)
    assert res.returncode == 0 and f"revision {head()}" in res.stdout, res.stderr
    res = run("db", "set-password", "admin", *where)
    assert res.returncode == 2 and "no user 'admin'" in res.stderr

    url = where[1] if db == "postgresql" else f"sqlite+aiosqlite:///{tmp_path / 'd' / 'sgtm.db'}"

    async def add_admin_then_read() -> str:
        from server.app import ensure_admin

        engine = make_engine(url)
        await ensure_admin(make_sessionmaker(engine), "first-password", announce=lambda _m: None)
        await engine.dispose()
        return url

    asyncio.run(add_admin_then_read())
    res = run("db", "set-password", "admin", "--password", "second-password", *where)
    assert res.returncode == 0, res.stderr

    async def stored() -> str:
        engine = make_engine(url)
        async with make_sessionmaker(engine)() as s:
            h = await s.scalar(select(User.password_hash).where(User.username == "admin"))
        await engine.dispose()
        return h

    h = asyncio.run(stored())
    assert verify_password("second-password", h) and not verify_password("first-password", h)


@pytest.mark.slow
def test_bench_api_reports_latency_percentiles() -> None:
    res = run(
        "bench",
        "api",
        "--clients",
        "5",
        "--duration",
        "2",
        "--sim-trials",
        "0",
        "--listed",
        "3",
        "--client",
        "httpx",
        "--json",
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["requests"] > 10 and out["errors"] == 0 and out["client"] == "httpx"
    assert 0 < out["p50_ms"] <= out["p90_ms"] <= out["p99_ms"]


def test_bench_dashboard_rejects_bad_counts_in_one_line() -> None:
    res = run("bench", "dashboard", "--trials", "0")
    assert res.returncode == 2 and "--trials" in res.stderr and "Traceback" not in res.stderr, res.stderr
    res = run("bench", "soak", "--minutes", "0")
    assert res.returncode == 2 and "--minutes" in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_serve_names_a_bad_trusted_proxy(tmp_path) -> None:
    import os

    res = run("serve", "--data-dir", str(tmp_path / "d"), env={**os.environ, "SGTM_TRUSTED_PROXIES": "10.0.0.1,proxy"})
    assert res.returncode == 2 and "trusted_proxies" in res.stderr and "'proxy'" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_worker_and_no_runner_flags_name_their_problems(tmp_path) -> None:
    res = run("worker", "--kinds", "sim,gpu", "--data-dir", str(tmp_path))
    assert (
        res.returncode == 2
        and "gpu: the kinds are sim, train and robot" in res.stderr
        and "Traceback" not in res.stderr
    )
    res = run("worker", "--name", "bad name!", "--data-dir", str(tmp_path))
    assert res.returncode == 2 and "--name: String should match" in res.stderr and "Traceback" not in res.stderr
    res = run("serve", "--backend", "robot", "--data-dir", str(tmp_path))
    assert res.returncode == 2 and "--no-runner" in res.stderr


def test_serve_names_a_bad_cable_vertex_count(tmp_path) -> None:
    import os

    res = run("serve", "--data-dir", str(tmp_path / "d"), env={**os.environ, "SGTM_SIM_CABLE_VERTICES": "5"})
    assert res.returncode == 2 and "SGTM_SIM_CABLE_VERTICES: " in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
