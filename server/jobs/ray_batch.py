"""Simulated trials as Ray tasks (``sgtm bench trials --ray``): one task per trial, on a Ray cluster or on one
started in this process. A task lost to a node or worker failure is retried once by Ray, then reported as
interrupted and left out of the log, so a ``--resume`` runs it again. Ray is an optional extra (``sgtm[ray]``),
imported only here and only when asked for."""

from __future__ import annotations

import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from server.core import TrialSpec
from server.jobs.composition import run_sim_trial_sync

TASK_RETRIES = 1  # the rule: a task lost to a node failure is retried once
PROBE_TIMEOUT_S = 5.0


class RayUnavailable(RuntimeError):
    """Ray is not installed, or the cluster cannot be reached."""


@dataclass(frozen=True)
class Lost:
    """A trial whose task failed on every attempt (the node or its worker died)."""

    spec: TrialSpec
    error: str


def _ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise RayUnavailable("Ray is not installed: pip install 'sgtm[ray]' (or pip install ray)") from e
    return ray


def _probe(address: str) -> None:
    """Fail in seconds where no cluster listens (``ray.init`` retries for minutes, then exits the process)."""
    where = address.removeprefix("ray://")
    if ":" not in where:
        return  # "auto" and the like: Ray finds the cluster itself
    host, _, port = where.rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT_S).close()
    except (OSError, ValueError) as e:
        raise RayUnavailable(f"cannot reach the Ray cluster at {address}: {e}") from e


def connect(address: str, workers: int) -> Any:
    """Join the cluster at ``address``, or with ``local`` start one in this process with ``workers`` CPUs."""
    ray = _ray()
    try:
        if address == "local":
            # Ray runs its workers at nice 15; the local process pool's trials run at 0, and so do these
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            _probe(address)
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    except (ConnectionError, RuntimeError, ValueError, SystemExit) as e:
        raise RayUnavailable(f"cannot reach the Ray cluster at {address}: {e}") from e
    return ray


def run(
    specs: list[TrialSpec],
    address: str,
    workers: int,
    on_row: Callable[[dict], None],
    task: Callable[[TrialSpec], dict] = run_sim_trial_sync,
) -> list[Lost]:
    """Run every spec as a Ray task (one CPU each); ``on_row`` gets each finished trial's row as it arrives.
    Returns the trials that were lost after their retry."""
    ray = connect(address, workers)
    try:
        remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)(task)
        pending = {remote.remote(s): s for s in specs}
        lost: list[Lost] = []
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                spec = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as e:
                    lost.append(Lost(spec, f"{type(e).__name__}: {e}".splitlines()[0]))
                    continue
                on_row(row)
        return lost
    finally:
        ray.shutdown()
