"""The job runner: claims queued trials, runs simulated ones in worker processes (up to ``workers`` at once) and
robot ones one at a time in process, sends heartbeats, watches for cancels, and recovers after crashes."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
from collections.abc import Coroutine
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.ext.asyncio import async_sessionmaker

from server.config import Settings
from server.db.models import Job, JobKind, JobStatus, LabelSet, TrainingRun, Trial
from server.jobs import store
from server.jobs.bus import EventBus
from server.jobs.child_process import Supervised, supervise
from server.jobs.ingest import TrialIngest
from server.jobs.ray_trial import RayCluster, RayTrial, TaskLost, write_file
from server.jobs.robot_backend import NoRobot, RobotBackend
from server.jobs.trial_process import TrialProcess
from server.viz.live import VizHub

log = logging.getLogger("sgtm.jobs")
WORKER_KINDS = (JobKind.SIM_TRIAL, JobKind.LABEL_SET)  # the kinds that run in worker processes
# what each name of ``Settings.job_kinds`` takes, in the order the claim loop asks for them
KIND_GROUPS: dict[str, tuple[JobKind, ...]] = {
    "robot": (JobKind.ROBOT_TRIAL,),
    "sim": (JobKind.SIM_TRIAL, JobKind.LABEL_SET),
    "train": (JobKind.TRAIN, JobKind.SUGGEST),
}
CLAIM_ORDER = (JobKind.ROBOT_TRIAL, JobKind.SIM_TRIAL, JobKind.LABEL_SET, JobKind.TRAIN, JobKind.SUGGEST)


@dataclass
class _Running:
    job_id: int
    trial_id: int | None  # None for a label set's generation
    kind: JobKind
    task: asyncio.Task | None = None
    cancel: asyncio.Event = field(default_factory=asyncio.Event)
    viewing: bool = False  # a live 3-D view was opened for it
    finished: bool = False  # the trial logged trial_finished: its 3-D recording is kept

    @property
    def trial(self) -> int:
        """The trial this job runs (trial jobs only)."""
        if self.trial_id is None:
            raise RuntimeError(f"job {self.job_id} runs no trial")
        return self.trial_id


def spec_of(job: Job, trial: Trial) -> dict:
    """What the worker runs: the spec as launched (unset scene choices stay unset, so (tier, seed) means the
    same scene everywhere), falling back to the trial row."""
    if job.params.get("spec"):
        return dict(job.params["spec"])
    return {
        "tier": trial.tier,
        "seed": trial.seed,
        "knot": trial.knot,
        "tightness": trial.tightness,
        "position": trial.position,
        "separation": trial.separation,
        "policy": trial.policy,
        "perception": trial.perception,
        "backend": trial.backend,
        "time_cap_s": trial.time_cap_s,
    }


class JobRunner:
    def __init__(
        self,
        sm: async_sessionmaker,
        settings: Settings,
        bus: EventBus,
        robot: RobotBackend | None = None,
        viz: VizHub | None = None,
    ) -> None:
        self.sm, self.settings, self.bus, self.viz = sm, settings, bus, viz
        self.robot = robot or NoRobot()
        self.worker_id = store.worker_id(settings.worker_name)
        taken = {k for name in settings.job_kinds for k in KIND_GROUPS[name]}
        self.kinds = tuple(k for k in CLAIM_ORDER if k in taken)
        self.running: dict[int, _Running] = {}
        self._wake = asyncio.Event()
        self._tasks: list[asyncio.Task] = []
        self._closing_views: set[asyncio.Task] = set()
        self._stopping = False
        self.started = False
        self.recovered: list[store.Recovered] = []
        # simulated trials as Ray tasks on a cluster, in place of local worker processes
        self.cluster = RayCluster(settings.ray_address, settings.workers) if settings.ray_address else None

    @property
    def data_dir(self) -> Path:
        return self.settings.data_dir

    def slots(self, kind: JobKind) -> int:
        if kind in (JobKind.ROBOT_TRIAL, JobKind.TRAIN, JobKind.SUGGEST):  # one robot; one training; one suggester
            return 1 - sum(r.kind == kind for r in self.running.values())
        # simulated trials and label-set generation share the worker processes
        return self.settings.workers - sum(r.kind in WORKER_KINDS for r in self.running.values())

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        await self.recover()
        self._tasks = [
            asyncio.create_task(self._claim_loop(), name="jobs-claim"),
            asyncio.create_task(self._watch_loop(), name="jobs-watch"),
        ]
        for t in self._tasks:
            t.add_done_callback(self._loop_ended)
        self.started = True

    def _loop_ended(self, task: asyncio.Task) -> None:
        if not self._stopping and not task.cancelled():
            log.error("runner loop %s ended: %r; the runner is degraded", task.get_name(), task.exception())
            self.started = False  # /api/health reports it

    async def stop(self) -> None:
        """Graceful shutdown: simulated trials are killed and left to crash recovery (requeued on the next start,
        by the same rule as after a crash); a robot trial is cancelled through its safe stop and interrupted."""
        self._stopping = True
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        for r in list(self.running.values()):
            if r.task is not None:
                r.task.cancel()
        for r in list(self.running.values()):
            if r.task is not None:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await r.task
        if self._closing_views:  # recordings being written: let them finish
            await asyncio.wait(set(self._closing_views), timeout=60)
        if self.cluster is not None:
            await asyncio.to_thread(self.cluster.shutdown)
        self.started = False

    def wake(self) -> None:
        self._wake.set()

    async def recover(self) -> list[store.Recovered]:
        rec = await store.recover(
            self.sm,
            stale_after_s=self.settings.stale_after_s,
            sim_policy=self.settings.sim_crash_policy,
            sim_max_attempts=self.settings.sim_max_attempts,
        )
        for r in rec:
            trial_id = await self._trial_of(r.job_id)
            if trial_id is not None:
                await self._set_viewer(trial_id, None)  # its worker and viser server are gone
                ing = TrialIngest(self.sm, self.bus, self.data_dir, trial_id, r.attempt)
                await ing.note(
                    f"worker {r.previous_worker} died during attempt {r.attempt}: "
                    + ("requeued" if r.status == JobStatus.QUEUED else "interrupted"),
                    status=r.status.value,
                )
            log.warning("job %s (%s) recovered as %s", r.job_id, r.kind.value, r.status.value)
        self.recovered += rec
        if rec:
            self.wake()
        return rec

    async def _trial_of(self, job_id: int) -> int | None:
        async with self.sm() as s:
            return await s.scalar(select(Trial.id).where(Trial.job_id == job_id))

    # ------------------------------------------------------------------ loops
    async def _claim_loop(self) -> None:
        while not self._stopping:
            claimed = False
            for kind in self.kinds:
                while self.slots(kind) > 0:
                    try:
                        job_id = await store.claim(self.sm, kind, self.worker_id)
                    except Exception:  # database briefly unavailable: try again on the next round
                        log.exception("claim failed")
                        job_id = None
                    if job_id is None:
                        break
                    claimed = True
                    try:
                        await self._launch(job_id, kind)
                    except Exception as e:
                        log.exception("could not start job %s", job_id)
                        self.running.pop(job_id, None)
                        with contextlib.suppress(Exception):
                            await store.finish(
                                self.sm, job_id, JobStatus.FAILED, f"could not start: {e}", wid=self.worker_id
                            )
            if not claimed:
                self._wake.clear()
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(1.0):
                        await self._wake.wait()

    async def _watch_loop(self) -> None:
        """Heartbeats for running jobs, cancel flags set by other processes, and periodic recovery."""
        last_beat = last_recover = 0.0
        loop = asyncio.get_running_loop()
        while not self._stopping:
            await asyncio.sleep(0.5)
            now = loop.time()
            ids = list(self.running)
            try:
                for job_id in await store.cancel_requested(self.sm, ids):
                    self.cancel_local(job_id)
                if now - last_beat >= self.settings.heartbeat_s:
                    owned = await store.heartbeat(self.sm, ids, self.worker_id)
                    for job_id in set(ids) - owned:
                        if job_id in self.running:  # recovered elsewhere: this copy must not go on
                            log.warning("job %s is no longer ours; stopping it", job_id)
                            self.cancel_local(job_id)
                    last_beat = now
                if now - last_recover >= self.settings.stale_after_s:
                    await self.recover()
                    last_recover = now
            except Exception:
                log.exception("runner watch loop")

    def cancel_local(self, job_id: int) -> bool:
        r = self.running.get(job_id)
        if r is None:
            return False
        r.cancel.set()
        return True

    # ------------------------------------------------------------------ execution
    async def _launch(self, job_id: int, kind: JobKind) -> None:
        if kind == JobKind.LABEL_SET:
            await self._launch_label_set(job_id)
            return
        if kind == JobKind.TRAIN:
            await self._launch_training(job_id)
            return
        if kind == JobKind.SUGGEST:
            await self._launch_suggestions(job_id)
            return
        async with self.sm() as s:
            job = await s.get(Job, job_id)
            trial = await s.scalar(select(Trial).where(Trial.job_id == job_id))
        if trial is None:
            await store.finish(self.sm, job_id, JobStatus.FAILED, "job has no trial")
            return
        r = _Running(job_id, trial.id, kind)
        self.running[job_id] = r
        runner = self._run_sim if kind == JobKind.SIM_TRIAL else self._run_robot
        r.task = asyncio.create_task(self._guard(r, runner(r, spec_of(job, trial), job.attempt)), name=f"job-{job_id}")

    async def _launch_label_set(self, job_id: int) -> None:
        from server.jobs.label_set_job import run_label_set

        async with self.sm() as s:
            set_id = await s.scalar(select(LabelSet.id).where(LabelSet.job_id == job_id))
        if set_id is None:
            await store.finish(self.sm, job_id, JobStatus.FAILED, "job has no label set")
            return
        r = _Running(job_id, None, JobKind.LABEL_SET)
        self.running[job_id] = r
        work = run_label_set(self.sm, self.settings, set_id, r.cancel)
        r.task = asyncio.create_task(self._guard(r, work), name=f"job-{job_id}")

    async def _launch_training(self, job_id: int) -> None:
        from server.jobs.train_job import run_training

        async with self.sm() as s:
            run_id = await s.scalar(select(TrainingRun.id).where(TrainingRun.job_id == job_id))
        if run_id is None:
            await store.finish(self.sm, job_id, JobStatus.FAILED, "job has no training run")
            return
        r = _Running(job_id, None, JobKind.TRAIN)
        self.running[job_id] = r
        work = run_training(self.sm, self.settings, self.bus, run_id, r.cancel)
        r.task = asyncio.create_task(self._guard(r, work), name=f"job-{job_id}")

    async def _launch_suggestions(self, job_id: int) -> None:
        from server.jobs.suggest_job import run_suggestions

        async with self.sm() as s:
            job = await s.get(Job, job_id)
        assert job is not None
        r = _Running(job_id, None, JobKind.SUGGEST)
        self.running[job_id] = r
        work = run_suggestions(self.sm, self.settings, dict(job.params), r.cancel)
        r.task = asyncio.create_task(self._guard(r, work), name=f"job-{job_id}")

    async def _guard(self, r: _Running, coro: Coroutine[Any, Any, tuple[JobStatus, str | None]]) -> None:
        try:
            status, error = await coro
            await store.finish(self.sm, r.job_id, status, error, wid=self.worker_id)
        except asyncio.CancelledError:
            raise
        except TaskLost as e:
            now = await store.requeue_lost(self.sm, r.job_id, self.worker_id, self.settings.sim_max_attempts, str(e))
            log.warning("job %s lost its Ray task (%s): %s", r.job_id, e, now.value)
        except Exception as e:
            log.exception("job %s failed", r.job_id)
            await store.finish(self.sm, r.job_id, JobStatus.FAILED, f"{type(e).__name__}: {e}", wid=self.worker_id)
        finally:
            self.running.pop(r.job_id, None)
            if r.trial_id is not None:
                self.bus.publish(r.trial_id)
            self.wake()
            if not self._stopping:  # on shutdown the app closes every view itself
                self._close_view(r)

    def recording_path(self, trial_id: int) -> Path:
        """Where a finished trial's 3-D recording is kept (the latest attempt's)."""
        return self.settings.trials_dir / str(trial_id) / "scene.viser"

    async def _open_view(self, r: _Running) -> bool:
        if self.viz is None:
            return False
        try:
            scene = await asyncio.to_thread(self.viz.open, r.trial)
            r.viewing = True
            host = self.settings.viewer_host
            if host in ("0.0.0.0", "::"):
                host = socket.gethostname()
            await self._set_viewer(r.trial, {"url": f"ws://{host}:{scene.port}", "state": "live"})
        except Exception:  # the 3-D view is a convenience: a trial runs without it
            log.exception("trial %s: could not start its 3-D view", r.trial)
        return r.viewing

    async def _set_viewer(self, trial_id: int, viewer: dict[str, Any] | None) -> None:
        """Tell every web process where the trial's live view is (or that it is closing, or gone)."""
        if viewer is not None:
            viewer = {**viewer, "worker": self.worker_id}
        async with self.sm() as s, s.begin():
            await s.execute(update(Trial).where(Trial.id == trial_id).values(viewer=viewer))

    def _close_view(self, r: _Running) -> None:
        """Write the recording and stop the view in the background, after the job's status is stored: a slow
        disk or a stuck viser server never holds a finished trial in ``running``."""
        viz = self.viz
        if viz is None or not r.viewing or r.trial_id is None:
            return
        keep = self.recording_path(r.trial) if r.finished else None

        async def close() -> None:
            with contextlib.suppress(Exception):  # only what web processes are told: the close goes on regardless
                await self._set_viewer(r.trial, {"url": None, "state": "closing"})
            try:
                await asyncio.to_thread(viz.close, r.trial, keep)
            except Exception:
                log.exception("trial %s: could not save its 3-D recording", r.trial)
            with contextlib.suppress(Exception):
                await self._set_viewer(r.trial, None)

        task = asyncio.create_task(close(), name=f"view-close-{r.trial}")
        self._closing_views.add(task)
        task.add_done_callback(self._closing_views.discard)

    async def _run_sim(self, r: _Running, spec: dict, attempt: int) -> tuple[JobStatus, str | None]:
        ingest = TrialIngest(self.sm, self.bus, self.data_dir, r.trial, attempt)
        ingest.dir.mkdir(parents=True, exist_ok=True)
        scene = await self._open_view(r)
        proc: Supervised
        if self.cluster is not None:
            ray = await self.cluster.ray()
            proc = await asyncio.to_thread(RayTrial, ray, spec, scene)
        else:
            proc = TrialProcess(spec, ingest.dir, nice=self.settings.worker_nice, scene=scene)
        error: str | None = None

        async def handle(kind: str, payload: Any) -> None:
            nonlocal error
            if kind == "file":  # recorded on a Ray node: stored here before the event that names it
                await asyncio.to_thread(write_file, ingest.dir, payload)
            elif kind == "event":
                await ingest.event(payload)
            elif kind == "scene" and self.viz is not None:
                self.viz.push(r.trial, payload)
            elif kind == "error":
                error = str(payload)

        code = await supervise(proc, r.cancel, self.settings.cancel_grace_s, handle)
        return self._final(ingest, r, error, code)

    def _final(
        self, ingest: TrialIngest, r: _Running, error: str | None, code: int | None
    ) -> tuple[JobStatus, str | None]:
        fin = ingest.finished
        r.finished = fin is not None
        if fin is not None and fin.get("reason") == "cancelled":
            return JobStatus.CANCELLED, None
        if fin is not None:
            return JobStatus.SUCCEEDED, None
        if r.cancel.is_set():
            return JobStatus.CANCELLED, error
        return JobStatus.FAILED, error or f"trial process exited with code {code} before finishing"

    async def _run_robot(self, r: _Running, spec: dict, attempt: int) -> tuple[JobStatus, str | None]:
        """A robot trial runs in this process (the robot drivers are async I/O), one at a time."""
        from server.core import TrialSpec
        from server.jobs.composition import TrialSinks, perception_for, run_on_session
        from server.jobs.launch import PERCEPTION_MODELS

        ingest = TrialIngest(self.sm, self.bus, self.data_dir, r.trial, attempt)
        session = await self.robot.open(spec)
        viz = self.viz if await self._open_view(r) else None
        sinks = TrialSinks(
            record_to=ingest.dir,
            on_event=lambda ev: ingest.event(ev.model_dump(mode="json")),
            on_scene=(lambda up: viz.push(r.trial, up)) if viz is not None else None,
        )
        try:
            models = spec.pop(PERCEPTION_MODELS, None)
            perception = await asyncio.to_thread(perception_for, spec["perception"], models)
            await run_on_session(TrialSpec(**spec), session, sinks, perception=perception, cancel=r.cancel)
        except asyncio.CancelledError:
            await asyncio.shield(session.robot.stop())
            await store.finish(
                self.sm, r.job_id, JobStatus.INTERRUPTED, "service stopped during a robot trial", wid=self.worker_id
            )
            raise
        finally:
            await session.aclose()
        return self._final(ingest, r, None, 0)
