"""Service settings: command-line flags override ``SGTM_*`` environment variables, which override defaults."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="SGTM_", extra="ignore")

    host: str = "127.0.0.1"  # loopback unless an operator opens it deliberately
    port: int = Field(8000, ge=0, le=65535)
    data_dir: Path = Path("data")  # SQLite database, trial records (events, frames), checkpoints
    database_url: str | None = None  # None: SQLite (WAL) at data_dir/sgtm.db; postgresql://... for labs
    backend: Literal["sim", "robot"] = "sim"  # default for new trials; "robot" means a YuMi + PhoXi is attached
    robot_config: Path | None = None  # the lab config (TOML) of the attached YuMi and PhoXi
    workers: int = Field(2, ge=1, le=64)  # simulated trials in parallel, each in its own process (or Ray task)
    # Simulated trials as Ray tasks on this cluster ("local": one started in this process with ``workers``
    # CPUs) in place of local processes; events and frames come back to this service's database and disk
    ray_address: str | None = None

    # Job runner
    heartbeat_s: float = Field(5.0, gt=0)
    stale_after_s: float = Field(30.0, gt=0)  # a running job whose heartbeat is older belongs to a dead worker
    sim_crash_policy: Literal["requeue", "interrupt"] = "requeue"  # robot trials are always interrupted
    sim_max_attempts: int = Field(2, ge=1)
    worker_nice: int = Field(10, ge=0, le=19)  # simulation processes yield the CPU to the API
    cancel_grace_s: float = Field(60.0, gt=0)  # wall time a cancelled trial gets to reach a safe point
    batch_priority: int = 10  # batch trials queue behind single launches (lower runs first)
    run_jobs: bool = True  # False: a web-only process (sgtm serve --no-runner); workers run its jobs
    # What this process's runner takes: sim (simulated trials, label sets), train (training, model suggestions),
    # robot (robot trials; one at a time across all workers, enforced in the database)
    job_kinds: tuple[Literal["sim", "train", "robot"], ...] = ("sim", "train", "robot")
    worker_name: str | None = Field(None, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")  # names the jobs it runs
    # The simulator behind the robot backend interface, for a robot slot without a robot (demos and tests of
    # the one-robot rule); never on a service with a lab config
    robot_standin: bool = False
    worker_alive_file: Path | None = None  # sgtm worker touches it every 10 s while its runner runs (health checks)
    # The simulated cable's vertices (None: the simulator's 201); fewer halve a trial's physics for smoke tests of a
    # deployment, but tight knots slip through a coarse cable. Trial processes read SGTM_SIM_CABLE_VERTICES too.
    sim_cable_vertices: int | None = Field(None, ge=11, le=1001)
    viewer: bool = True  # a live 3-D view (viser on 127.0.0.1) and a .viser recording per trial
    # where a worker's viser servers listen, for web processes elsewhere to relay: keep it on a private network
    viewer_host: str = "127.0.0.1"
    label_lease_s: float = Field(600.0, gt=0)  # an image opened for labelling is held for its labeller this long
    # the models that ship in the package enter the registry on first start (each active where its role has none)
    shipped_models: bool = True

    # Accounts and HTTP
    admin_password: str | None = None  # SGTM_ADMIN_PASSWORD; otherwise random, printed once on first start
    session_ttl_h: float = Field(12.0, gt=0)
    cookie_secure: bool = False  # set behind HTTPS (a trusted proxy's X-Forwarded-Proto: https also sets it)
    public_docs: bool = False  # /api/docs and /api/openapi.json for anyone; otherwise for signed-in users
    max_body_bytes: int = Field(1_000_000, gt=0)
    # Addresses or networks of the reverse proxies whose X-Forwarded-For/-Proto are believed (comma-separated,
    # e.g. "10.0.0.2,192.168.1.0/24"); empty: forwarded headers are ignored, from anyone
    trusted_proxies: str = ""
    # Connection limits (server/api/transport.py), so slow or huge requests cannot hold the service
    header_timeout_s: float = Field(10.0, gt=0, le=10.0)
    body_timeout_s: float = Field(30.0, gt=0)
    max_header_bytes: int = Field(16 * 1024, ge=1024, le=1024 * 1024)
    max_connections: int = Field(1000, ge=8)
    viewer_ticket_ttl_s: float = Field(300.0, gt=0, le=3600)  # a 3-D view ticket connects within this
    # What one client may queue (server/api/quotas.py)
    max_batch_trials: int = Field(100, ge=1, le=10_000)
    max_queued_jobs_per_user: int = Field(200, ge=1)
    max_time_cap_s: float = Field(3600.0, gt=0, le=7200)

    # Login throttle (server/api/throttle.py): per (username, address) a progressive backoff after the free
    # failures, and a cap per address over all usernames; never a lock on the account itself
    login_max_failures: int = Field(5, ge=1)
    login_window_s: float = Field(300.0, gt=0)
    login_backoff_max_s: float = Field(60.0, gt=0)
    login_address_max_failures: int = Field(20, ge=1)

    @model_validator(mode="after")
    def _heartbeat_before_stale(self) -> Settings:
        if self.heartbeat_s * 2 > self.stale_after_s:
            raise ValueError(
                f"heartbeat_s ({self.heartbeat_s:g}) must be at most half of stale_after_s "
                f"({self.stale_after_s:g}), or live jobs would be recovered as dead"
            )
        return self

    @model_validator(mode="after")
    def _one_robot_source(self) -> Settings:
        if self.robot_standin and self.robot_config is not None:
            raise ValueError("robot_standin and robot_config exclude each other: a lab's robot is never simulated")
        if not self.job_kinds:
            raise ValueError("job_kinds must name at least one of sim, train, robot")
        return self

    @model_validator(mode="after")
    def _proxies_are_addresses(self) -> Settings:
        for entry in self.proxy_list:
            try:
                ipaddress.ip_network(entry, strict=False)
            except ValueError:
                raise ValueError(f"trusted_proxies: {entry!r} is not an IP address or network") from None
        return self

    @property
    def proxy_list(self) -> list[str]:
        return [p.strip() for p in self.trusted_proxies.split(",") if p.strip()]

    @property
    def db_url(self) -> str:
        return self.database_url or f"sqlite+aiosqlite:///{(self.data_dir / 'sgtm.db').resolve()}"

    @property
    def trials_dir(self) -> Path:
        return self.data_dir / "trials"
