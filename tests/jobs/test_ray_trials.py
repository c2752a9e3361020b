"""The service's simulated trials as Ray tasks (``sgtm serve --ray local``): a batch runs on the cluster and its
trials look like local ones (events streamed back to the service's database, frame files shipped back to its
disk); a task whose Ray worker is killed mid-trial is requeued as a new attempt once, then interrupted; a task
that sends its last messages and ends while the runner's poll waits has every message read."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time

import httpx
import pytest

from server.jobs.ray_trial import RayTrial, TaskLost
from server.testing.live_server import start, wait_for

pytestmark = pytest.mark.slow


def _kill_trial_task() -> bool:
    """kill -9 the Ray worker running a trial (Ray titles it after the task)."""
    return subprocess.run(["pkill", "-9", "-f", "ray::_trial_task"], capture_output=True).returncode == 0


def test_a_batch_on_ray_and_a_lost_task(tmp_path) -> None:
    srv = start(tmp_path / "data", workers=2, extra_args=("--ray", "local"), timeout_s=180)
    try:
        h, c = srv.token(), httpx.Client(base_url=srv.url, timeout=30)
        batch = c.post("/api/batches", json={"tiers": [0], "per_tier": 2, "time_cap_s": 5}, headers=h).json()
        ids = batch["trial_ids"]

        def finished() -> list[dict] | None:
            ts = [c.get(f"/api/trials/{i}", headers=h).json() for i in ids]
            return ts if all(t["status"] not in ("queued", "running") for t in ts) else None

        for t in wait_for(finished, 900, "the batch to finish on Ray"):
            assert t["status"] == "succeeded" and t["actions"] >= 1, (t["status"], t["error"])
            events = c.get(f"/api/trials/{t['id']}/events", headers=h).json()
            assert events[0]["type"] == "trial_started" and events[-1]["type"] == "trial_finished"
            frames = c.get(f"/api/trials/{t['id']}/frames", headers=h).json()
            assert frames, "no frames came back from the Ray task"
            png = c.get(frames[0]["urls"]["gray"], headers=h)
            assert png.status_code == 200 and png.content[:4] == b"\x89PNG"
        assert c.get(f"/api/batches/{batch['id']}", headers=h).json()["progress"]["succeeded"] == 2

        tid = c.post("/api/trials", json={"tier": 0, "seed": 9, "time_cap_s": 900}, headers=h).json()["id"]
        for attempt in (1, 2):
            wait_for(
                lambda a=attempt: (
                    (t := c.get(f"/api/trials/{tid}", headers=h).json())["status"] == "running"
                    and t["attempt"] == a
                    and t["actions"] >= 1
                ),
                600,
                f"attempt {attempt} under way",
            )
            deadline = time.monotonic() + 30
            while not _kill_trial_task():
                assert time.monotonic() < deadline, "no Ray worker runs the trial"
                time.sleep(0.5)
        t = wait_for(
            lambda: (t := c.get(f"/api/trials/{tid}", headers=h).json())["status"] == "interrupted" and t,
            120,
            "the trial to be interrupted after its second loss",
        )
        assert "interrupted" in t["error"] and t["attempt"] == 2, t
    finally:
        srv.stop()


def _late_burst(spec: dict, out, control, scene: bool) -> int:
    """A stand-in trial task: quiet until told (so the runner's first poll comes back empty), then its events,
    its "done", and its end."""
    control.get(block=True)
    for seq in range(3):
        out.put(("event", {"seq": seq}))
    out.put(("done", None))
    return 0


class _EndsDuringThePoll(RayTrial):
    """Asked whether the task is alive, answers only once it has ended: as when the task sends its last messages
    and ends between a poll that timed out and that question (seen on a loaded host as a trial "exited with code
    0 before finishing")."""

    def alive(self) -> bool:
        self._control.put("go")
        self._ray.wait([self._ref], timeout=60)
        return False


def test_messages_sent_just_before_the_task_ends_are_all_read() -> None:
    from server.jobs import ray_batch

    ray = ray_batch.connect("local", 1)
    try:
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import the tests
        trial = _EndsDuringThePoll(ray, {}, False, task=_late_burst)

        async def read() -> list:
            return [m async for m in trial.messages()]

        assert asyncio.run(read()) == [("event", {"seq": s}) for s in range(3)]
        assert asyncio.run(trial.join()) == 0
    finally:
        ray.shutdown()


def test_a_message_queue_lost_with_its_node_is_a_lost_task() -> None:
    from server.jobs import ray_batch

    ray = ray_batch.connect("local", 1)
    try:
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        trial = RayTrial(ray, {}, False, task=_late_burst)  # stays quiet: nothing tells it to go
        ray.kill(trial._out.actor)

        async def read() -> list:
            return [m async for m in trial.messages()]

        with pytest.raises(TaskLost, match="message queue died"):
            asyncio.run(read())
        trial.kill()
    finally:
        ray.shutdown()
