"""Job control that every kind of job's routes share: cancelling one (a trial, a training run)."""

from __future__ import annotations

from fastapi import HTTPException, Request
from sqlalchemy.ext.asyncio import AsyncSession

from server.api.deps import services
from server.db.models import Job
from server.jobs import store


async def cancel(s: AsyncSession, request: Request, job: Job, name: str) -> None:
    """Ask ``job`` to stop (queued: at once; running: at its next safe point) and commit; 409 once it has finished.
    ``name`` says what the job is in the message ("trial 3")."""
    if job.status.finished:
        raise HTTPException(409, f"{name} already finished ({job.status.value})")
    await store.request_cancel(s, job)
    await s.commit()
    runner = services(request).runner
    if runner is not None:
        runner.cancel_local(job.id)
    s.expire_all()
