"""Queue operations on the ``jobs`` table: enqueue, atomic claim, heartbeats, finish, cancel and crash recovery."""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from datetime import timedelta
from typing import Any, cast

from sqlalchemy import CursorResult, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession, async_sessionmaker

from server.db.base import utcnow
from server.db.models import Job, JobKind, JobStatus


def worker_id(name: str | None = None) -> str:
    """``[name@]host:pid``: the name an operator gave the worker (``sgtm worker --name``), and host and pid so
    recovery can tell a dead local worker at once instead of waiting for its heartbeat to age."""
    where = f"{socket.gethostname()}:{os.getpid()}"
    return f"{name}@{where}" if name else where


def _local_worker_dead(wid: str | None) -> bool:
    if not wid or ":" not in wid:
        return False
    host, _, pid = wid.rpartition("@")[2].rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return False
    if int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


async def claim(sm: async_sessionmaker, kind: JobKind, wid: str) -> int | None:
    """Take the next queued job of ``kind``: one UPDATE ... WHERE status='queued' RETURNING, so two claimers never
    get the same job (on PostgreSQL the candidate row is also locked with SKIP LOCKED). A robot trial is refused
    while another runs anywhere: the ``uq_jobs_one_running_robot`` index allows one running robot row."""
    try:
        return await _claim(sm, kind, wid)
    except IntegrityError:
        if kind != JobKind.ROBOT_TRIAL:
            raise
        return None  # another worker's robot trial is running


async def _claim(sm: async_sessionmaker, kind: JobKind, wid: str) -> int | None:
    async with sm() as s, s.begin():
        pick = (
            select(Job.id)
            .where(Job.status == JobStatus.QUEUED, Job.kind == kind)
            .order_by(Job.priority, Job.id)
            .limit(1)
        )
        if s.bind.dialect.name == "postgresql":
            pick = pick.with_for_update(skip_locked=True)
        now = utcnow()
        stmt = (
            update(Job)
            .where(Job.id == pick.scalar_subquery(), Job.status == JobStatus.QUEUED)
            .values(status=JobStatus.RUNNING, worker_id=wid, started_at=now, heartbeat_at=now, attempt=Job.attempt + 1)
            .returning(Job.id)
            .execution_options(synchronize_session=False)
        )
        return (await s.execute(stmt)).scalar_one_or_none()


async def heartbeat(sm: async_sessionmaker, ids: list[int], wid: str) -> set[int]:
    """Refresh this worker's running jobs; returns the ids it still owns (a job missing from the answer was
    recovered by someone else and must be stopped here)."""
    if not ids:
        return set()
    async with sm() as s, s.begin():
        res = await s.execute(
            update(Job)
            .where(Job.id.in_(ids), Job.worker_id == wid, Job.status == JobStatus.RUNNING)
            .values(heartbeat_at=utcnow())
            .returning(Job.id)
            .execution_options(synchronize_session=False)
        )
        return {r[0] for r in res}


async def finish(
    sm: async_sessionmaker, job_id: int, status: JobStatus, error: str | None = None, *, wid: str | None = None
) -> bool:
    """End a running job. With ``wid``, only while that worker still owns it (a job recovered and reclaimed
    elsewhere keeps its new owner's status). Returns whether the row changed."""
    async with sm() as s, s.begin():
        q = update(Job).where(Job.id == job_id, Job.status == JobStatus.RUNNING)
        if wid is not None:
            q = q.where(Job.worker_id == wid)
        res = await s.execute(
            q.values(status=status, error=error, finished_at=utcnow(), cancel_requested=False).execution_options(
                synchronize_session=False
            )
        )
        return res.rowcount == 1


async def requeue_lost(sm: async_sessionmaker, job_id: int, wid: str, max_attempts: int, why: str) -> JobStatus:
    """A running simulated trial whose executor was lost (a Ray node or worker died): queued again while attempts
    remain and no cancel is pending, else interrupted, naming why. Only while ``wid`` still owns it."""
    async with sm() as s, s.begin():
        job = await s.get(Job, job_id)
        if job is None or job.status != JobStatus.RUNNING or job.worker_id != wid:
            return job.status if job is not None else JobStatus.INTERRUPTED
        again = not job.cancel_requested and job.attempt < min(job.max_attempts, max_attempts)
        values: dict[str, Any] = {"cancel_requested": False}
        if again:
            values.update(status=JobStatus.QUEUED, worker_id=None, heartbeat_at=None, error=f"requeued: {why}")
        else:
            values.update(status=JobStatus.INTERRUPTED, finished_at=utcnow(), error=f"interrupted: {why}")
        await s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.RUNNING, Job.worker_id == wid)
            .values(**values)
            .execution_options(synchronize_session=False)
        )
        return values["status"]


async def cancel_requested(sm: async_sessionmaker, ids: list[int]) -> set[int]:
    if not ids:
        return set()
    async with sm() as s:
        rows = await s.execute(select(Job.id).where(Job.id.in_(ids), Job.cancel_requested.is_(True)))
        return {r[0] for r in rows}


async def request_cancel(s: AsyncSession, job: Job) -> JobStatus:
    """Cancel a queued job at once; flag a running one (its runner stops it at the next safe point)."""
    if job.status == JobStatus.QUEUED:
        res = await s.execute(
            update(Job)
            .where(Job.id == job.id, Job.status == JobStatus.QUEUED)
            .values(status=JobStatus.CANCELLED, finished_at=utcnow())
            .execution_options(synchronize_session=False)
        )
        if cast(CursorResult[Any], res).rowcount == 1:
            return JobStatus.CANCELLED
        await s.refresh(job)
    if job.status == JobStatus.RUNNING:
        await s.execute(
            update(Job)
            .where(Job.id == job.id)
            .values(cancel_requested=True)
            .execution_options(synchronize_session=False)
        )
    return job.status


@dataclass(frozen=True)
class Recovered:
    job_id: int
    kind: JobKind
    status: JobStatus  # queued again, or interrupted
    previous_worker: str | None
    attempt: int


async def recover(
    sm: async_sessionmaker, *, stale_after_s: float, sim_policy: str, sim_max_attempts: int
) -> list[Recovered]:
    """Jobs a dead worker left ``running``: robot trials become ``interrupted`` (the cable and robot are in an
    unknown state, an operator must reset them); simulated trials are requeued while attempts remain, by policy;
    label-set generation and training runs are requeued while attempts remain (they resume)."""
    cutoff = utcnow() - timedelta(seconds=stale_after_s)
    out: list[Recovered] = []
    async with sm() as s, s.begin():
        running = (await s.execute(select(Job).where(Job.status == JobStatus.RUNNING))).scalars().all()
        for job in running:
            stale = job.heartbeat_at is None or job.heartbeat_at < cutoff
            if not (stale or _local_worker_dead(job.worker_id)):
                continue
            # a label set's generation and a training run resume where they stopped, so they are always requeued
            # while attempts remain
            requeue = (
                (
                    (job.kind == JobKind.SIM_TRIAL and sim_policy == "requeue")
                    or job.kind in (JobKind.LABEL_SET, JobKind.TRAIN, JobKind.SUGGEST)
                )
                and not job.cancel_requested
                and job.attempt < min(job.max_attempts, sim_max_attempts)
            )
            new = JobStatus.QUEUED if requeue else JobStatus.INTERRUPTED
            values: dict = {"status": new, "cancel_requested": False}
            if requeue:
                values.update(worker_id=None, heartbeat_at=None)
            elif job.cancel_requested:  # the operator's cancel stands: it was never to run again
                new = JobStatus.CANCELLED
                values.update(
                    status=new,
                    finished_at=utcnow(),
                    error=f"cancelled; worker {job.worker_id} stopped before reaching a safe point",
                )
            else:
                values.update(
                    finished_at=utcnow(),
                    error=f"interrupted: worker {job.worker_id} stopped while the job ran"
                    + ("; reset the cable and the robot, then relaunch" if job.kind == JobKind.ROBOT_TRIAL else ""),
                )
            # only if nothing changed since the read: a heartbeat in between means the worker is alive
            same = [
                Job.id == job.id,
                Job.status == JobStatus.RUNNING,
                Job.attempt == job.attempt,
                Job.worker_id == job.worker_id if job.worker_id is not None else Job.worker_id.is_(None),
                Job.heartbeat_at == job.heartbeat_at if job.heartbeat_at is not None else Job.heartbeat_at.is_(None),
            ]
            res = await s.execute(
                update(Job).where(*same).values(**values).execution_options(synchronize_session=False)
            )
            if res.rowcount == 1:
                out.append(Recovered(job.id, job.kind, new, job.worker_id, job.attempt))
    return out
