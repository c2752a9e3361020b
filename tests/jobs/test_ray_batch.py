"""Simulated trials as Ray tasks on a Ray cluster started in the test: every trial's row arrives; a task whose
worker dies is retried once and then succeeds; one whose worker dies every time is reported lost (interrupted),
not passed on. The trial function here stands in for the physics (tests/cli runs a real trial on Ray)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from server.core import TrialSpec
from server.jobs import ray_batch

pytestmark = pytest.mark.slow


def _flaky(markers: Path) -> Callable[[TrialSpec], dict]:
    """Seed 1: its worker dies on the first attempt only. Seed 2: on every attempt. Others return at once."""

    def trial(spec: TrialSpec) -> dict:
        marker = markers / f"seed-{spec.seed}"
        if spec.seed == 2 or (spec.seed == 1 and not marker.exists()):
            marker.touch()
            os._exit(1)  # the worker process dies, as it does when its node fails
        return {"spec": spec.to_dict(), "result": {"reason": "stand-in"}}

    return trial


def test_a_lost_task_is_retried_once_then_reported_interrupted(tmp_path) -> None:
    import ray

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import the tests
    rows: list[dict] = []
    specs = [TrialSpec(tier=0, seed=s, time_cap_s=5) for s in (0, 1, 2)]
    lost = ray_batch.run(specs, "local", 2, rows.append, task=_flaky(tmp_path))
    assert sorted(r["spec"]["seed"] for r in rows) == [0, 1]  # seed 1 succeeded on its retry
    assert [g.spec.seed for g in lost] == [2] and "WorkerCrashedError" in lost[0].error
    assert (tmp_path / "seed-1").exists()


def test_an_unreachable_cluster_is_a_clear_error() -> None:
    with pytest.raises(ray_batch.RayUnavailable, match=r"cannot reach the Ray cluster at 127\.0\.0\.1:1"):
        ray_batch.connect("127.0.0.1:1", 1)
