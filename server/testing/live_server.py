"""A real ``sgtm serve`` process in a fresh data directory, and real ``sgtm worker`` processes beside it: for the
API benchmark and for the tests that need uvicorn, streaming, several processes, or a kill -9."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import httpx

ADMIN_PASSWORD = "live-admin-password"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class _Process:
    proc: subprocess.Popen

    def children(self) -> list[int]:
        out = subprocess.run(["pgrep", "-P", str(self.proc.pid)], capture_output=True, text=True).stdout
        return [int(x) for x in out.split()]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)

    def kill9(self) -> None:
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)


@dataclass
class LiveServer(_Process):
    url: str
    log: Path
    data_dir: Path

    def token(self) -> dict[str, str]:
        """An admin bearer header."""
        with httpx.Client(base_url=self.url, timeout=30) as c:
            r = c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
            r.raise_for_status()
            t = c.post("/api/tokens", json={"name": "test"}, headers={"X-CSRF-Token": r.json()["csrf_token"]})
            t.raise_for_status()
            return {"Authorization": f"Bearer {t.json()['token']}"}


def start(
    data_dir: Path,
    *,
    database_url: str | None = None,
    workers: int = 2,
    env: dict | None = None,
    timeout_s: float = 90.0,
    cwd: Path | None = None,
    extra_args: tuple[str, ...] = (),
) -> LiveServer:
    """Start ``sgtm serve`` on a free loopback port and wait until its health check answers."""
    port = free_port()
    data_dir.mkdir(parents=True, exist_ok=True)
    log = data_dir / f"serve-{port}.log"
    cmd = [
        sys.executable,
        "-m",
        "server.cli",
        "serve",
        "--port",
        str(port),
        "--data-dir",
        str(data_dir),
        "--workers",
        str(workers),
        "--log-level",
        "warning",
    ]
    if database_url:
        cmd += ["--database-url", database_url]
    cmd += list(extra_args)
    full_env = {
        **os.environ,
        "SGTM_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "SGTM_HEARTBEAT_S": "1",
        "SGTM_SHIPPED_MODELS": "false",  # copying the shipped models into every test's registry is slow
        **(env or {}),
    }
    fh = open(log, "ab")  # noqa: SIM115 - the process owns it
    proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=full_env, cwd=cwd)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"sgtm serve exited with {proc.returncode}:\n{log.read_text()}")
        with contextlib.suppress(httpx.HTTPError):  # not listening yet
            if httpx.get(f"{url}/api/health", timeout=2).status_code == 200:
                return LiveServer(proc, url, log, data_dir)
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"sgtm serve did not answer within {timeout_s} s:\n{log.read_text()}")


@dataclass
class LiveWorker(_Process):
    name: str
    log: Path


def start_worker(
    data_dir: Path,
    database_url: str,
    name: str,
    *,
    kinds: str = "sim",
    slots: int = 1,
    env: dict | None = None,
    timeout_s: float = 90.0,
) -> LiveWorker:
    """Start ``sgtm worker`` on the database and data directory a ``start(..., extra_args=("--no-runner",))``
    server uses, and wait until it takes jobs."""
    data_dir.mkdir(parents=True, exist_ok=True)
    log = data_dir / f"worker-{name}.log"
    cmd = [sys.executable, "-m", "server.cli", "worker", "--data-dir", str(data_dir), "--database-url", database_url]
    cmd += ["--kinds", kinds, "--slots", str(slots), "--name", name, "--log-level", "warning"]
    full_env = {**os.environ, "SGTM_HEARTBEAT_S": "1", "SGTM_SHIPPED_MODELS": "false", **(env or {})}
    fh = open(log, "ab")  # noqa: SIM115 - the process owns it
    proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=full_env)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"sgtm worker exited with {proc.returncode}:\n{log.read_text()}")
        if ": taking " in log.read_text():
            return LiveWorker(proc, name, log)
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"sgtm worker did not start within {timeout_s} s:\n{log.read_text()}")


def wait_for(predicate, timeout_s: float, what: str, every_s: float = 0.3):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = predicate()
        if v:
            return v
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
