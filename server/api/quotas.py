"""Per-request and per-user limits on what a client can queue: the trials one batch may create, the largest time
cap, and the jobs one user may have waiting. A refused request names the limit and the setting that raises it."""

from __future__ import annotations

from fastapi import HTTPException
from sqlalchemy import func, select, union_all
from sqlalchemy.ext.asyncio import AsyncSession

from server.config import Settings
from server.db.models import Job, JobStatus, LabelSet, TrainingRun, Trial, User


def check_time_cap(settings: Settings, time_cap_s: float | None) -> None:
    if time_cap_s is not None and time_cap_s > settings.max_time_cap_s:
        raise HTTPException(
            422, f"time_cap_s: at most {settings.max_time_cap_s:g} s on this service (SGTM_MAX_TIME_CAP_S)"
        )


def check_batch_size(settings: Settings, trials: int) -> None:
    if trials > settings.max_batch_trials:
        raise HTTPException(
            422,
            f"per_tier: this batch would create {trials} trials; a batch holds at most "
            f"{settings.max_batch_trials} (SGTM_MAX_BATCH_TRIALS)",
        )


async def admit_jobs(s: AsyncSession, settings: Settings, user_id: int, adding: int) -> None:
    """Refuse (429) when the user's queued jobs, counting the ``adding`` this request has just flushed, pass the
    cap; the request's rows are rolled back. Counting after the insert makes concurrent requests count in turn:
    SQLite has one writer at a time, and on PostgreSQL the user's row is locked before the count."""
    if s.get_bind().dialect.name == "postgresql":
        # FOR NO KEY UPDATE: the inserted rows' foreign keys hold KEY SHARE on this row, which it must not wait on
        await s.execute(select(User.id).where(User.id == user_id).with_for_update(key_share=True))
    mine = union_all(
        select(Trial.job_id.label("job_id")).where(Trial.created_by == user_id),
        select(LabelSet.job_id).where(LabelSet.created_by == user_id, LabelSet.job_id.is_not(None)),
        select(TrainingRun.job_id).where(TrainingRun.created_by == user_id),
    ).subquery()
    queued = int(
        await s.scalar(
            select(func.count())
            .select_from(Job)
            .where(Job.status == JobStatus.QUEUED, Job.id.in_(select(mine.c.job_id)))
        )
        or 0
    )
    cap = settings.max_queued_jobs_per_user
    if queued > cap:
        await s.rollback()
        raise HTTPException(
            429,
            f"you have {queued - adding} queued jobs and this request adds {adding}; the limit is {cap} per user "
            "(SGTM_MAX_QUEUED_JOBS_PER_USER): wait for some to run, or cancel them",
        )
