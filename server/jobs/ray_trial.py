"""The service's simulated trials as Ray tasks (``SGTM_RAY_ADDRESS``): the runner claims a trial as usual, a Ray
task on any node of the cluster runs it, and the task streams back what a local trial process sends over its
pipe: events, 3-D view updates, errors, and the frame files it records, since the node need not share this
disk. The runner commits them exactly as for a local trial, so the dashboard cannot tell the two apart.

A task lost with its node or worker raises ``TaskLost``; the runner requeues the trial while attempts remain
(so a lost task is retried once by default), then marks it interrupted. Ray is an optional extra."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

POLL_S = 0.5


class TaskLost(RuntimeError):
    """The Ray task died with its node or worker process before the trial finished."""


def _trial_task(spec: dict, out: Any, control: Any, scene: bool) -> int:
    """On a Ray worker: run the trial into a scratch directory, sending every event and each new file."""
    import tempfile

    from server.core import TrialSpec
    from server.jobs.composition import TrialSinks, run_sim_trial
    from server.jobs.launch import PERCEPTION_MODELS

    with tempfile.TemporaryDirectory(prefix="sgtm-ray-trial-") as tmp:
        root = Path(tmp)
        shipped: set[str] = set()

        def ship(final: bool = False) -> None:
            for p in sorted(root.rglob("*")):
                rel = p.relative_to(root).as_posix()
                if p.is_file() and (final or (rel not in shipped and rel != "events.jsonl")):
                    out.put(("file", (rel, p.read_bytes())))
                    shipped.add(rel)

        def on_event(ev: Any) -> None:
            payload = ev.model_dump(mode="json")
            if "frame_id" in payload:  # the recorder wrote the capture's files before its event
                ship()
            out.put(("event", payload))

        async def main() -> None:
            stop = asyncio.Event()
            loop = asyncio.get_running_loop()

            def watch() -> None:  # the runner's cancel arrives on the control queue
                with contextlib.suppress(Exception):
                    control.get(block=True)
                    loop.call_soon_threadsafe(stop.set)

            threading.Thread(target=watch, daemon=True, name="ray-cancel-watch").start()
            sinks = TrialSinks(
                record_to=root,
                on_event=on_event,
                on_scene=(lambda up: out.put(("scene", up))) if scene else None,
            )
            models = spec.pop(PERCEPTION_MODELS, None)
            await run_sim_trial(TrialSpec(**spec), sinks, cancel=stop, models=models)

        try:
            asyncio.run(main())
        except BaseException as e:  # reported like a local trial process's failure
            out.put(("error", f"{type(e).__name__}: {e}"))
        finally:
            ship(final=True)
            out.put(("done", None))
    return 0


class RayCluster:
    """This runner's connection to the cluster, made on the first trial (``ray.init`` blocks: a thread)."""

    def __init__(self, address: str, cpus: int) -> None:
        self.address, self.cpus = address, cpus
        self._ray: Any = None
        self._lock = asyncio.Lock()

    async def ray(self) -> Any:
        from server.jobs.ray_batch import connect  # it imports the simulator: only where trials run

        async with self._lock:
            if self._ray is None:
                self._ray = await asyncio.to_thread(connect, self.address, self.cpus)
        return self._ray

    def shutdown(self) -> None:
        if self._ray is not None:
            self._ray.shutdown()
            self._ray = None


class RayTrial:
    """The runner's handle on one Ray-run trial, with the interface ``supervise`` drives (as ``ChildProcess``).
    ``task`` is what runs on the cluster: the trial, or a stand-in in tests."""

    def __init__(
        self, ray: Any, spec: dict, scene: bool, task: Callable[[dict, Any, Any, bool], int] = _trial_task
    ) -> None:
        from ray.util.queue import Queue

        self._ray = ray
        self._out = Queue(actor_options={"num_cpus": 0})
        self._control = Queue(actor_options={"num_cpus": 0})
        # no retries inside Ray: a retry is a new attempt, requeued by the runner with its own event stream
        remote = ray.remote(num_cpus=1, max_retries=0)(task)
        self._ref = remote.remote(spec, self._out, self._control, scene)
        self._done = False

    def alive(self) -> bool:
        ready, _ = self._ray.wait([self._ref], timeout=0)
        return not ready

    def cancel(self) -> None:
        with contextlib.suppress(Exception):
            self._control.put_nowait("cancel")

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self._ray.cancel(self._ref, force=True)

    async def messages(self) -> AsyncIterator[tuple[str, Any]]:
        """What the task sends, in order, until its "done"; ends early if the task ended without one (it raised, was
        cancelled, or its worker died: ``join`` says which). A queue lost with its node raises ``TaskLost``."""
        from ray.exceptions import RayActorError
        from ray.util.queue import Empty

        ended = False
        while not self._done:
            try:
                if ended:
                    kind, payload = await asyncio.to_thread(self._out.get_nowait)
                else:
                    kind, payload = await asyncio.to_thread(self._out.get, True, POLL_S)
            except Empty:
                if ended:  # drained without its "done"
                    return
                # The task may have sent its last messages and ended while this poll waited: each put returns once
                # the queue holds it, so whatever it sent is there to drain before its end is judged.
                ended = not self.alive()
                continue
            except RayActorError as e:
                raise TaskLost(f"the trial's message queue died: {type(e).__name__}") from None
            if kind == "done":
                self._done = True
                return
            yield kind, payload

    async def join(self) -> int | None:
        ray = self._ray
        try:
            return int(await asyncio.to_thread(ray.get, self._ref))
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError, ray.exceptions.ActorDiedError) as e:
            raise TaskLost(f"{type(e).__name__}: {e}".splitlines()[0]) from None
        except ray.exceptions.TaskCancelledError:
            return None
        finally:
            for q in (self._out, self._control):
                with contextlib.suppress(Exception):
                    q.shutdown()


def write_file(attempt_dir: Path, payload: tuple[str, bytes]) -> None:
    """Store a file a Ray task recorded under the attempt's directory (never outside it)."""
    rel, data = payload
    target = (attempt_dir / rel).resolve()
    if not target.is_relative_to(attempt_dir.resolve()):
        raise ValueError(f"a trial task sent a file outside its directory: {rel!r}")
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data)
