"""Trial rows and failure records as API models, and a trial by id (404 when there is none)."""

from __future__ import annotations

from fastapi import HTTPException
from sqlalchemy.ext.asyncio import AsyncSession

from server.api.schemas import FailureOut, TrialOut
from server.db.models import FailureRecord, Trial


def trial_out(t: Trial, modes: list[str]) -> TrialOut:
    j = t.job
    return TrialOut(
        id=t.id,
        status=j.status.value,
        tier=t.tier,
        knot=t.knot,
        tightness=t.tightness,
        position=t.position,
        separation=t.separation,
        seed=t.seed,
        policy=t.policy,
        perception=t.perception,
        backend=t.backend,
        time_cap_s=t.time_cap_s,
        batch_id=t.batch_id,
        created_at=t.created_at,
        started_at=j.started_at,
        finished_at=j.finished_at,
        attempt=j.attempt,
        error=j.error,
        cancel_requested=j.cancel_requested,
        actions=t.actions,
        current_primitive=t.current_primitive,
        clock_s=t.clock_s,
        result=t.result,
        failure_modes=modes,
        worker=j.worker_id,
    )


def failure_out(r: FailureRecord) -> FailureOut:
    return FailureOut(
        id=r.id,
        mode=r.mode,
        source=r.source.value,
        note=r.note,
        author=r.author.username if r.author else None,
        refers_to=r.refers_to_id,
        verdict=r.verdict.value if r.verdict else None,
        created_at=r.created_at,
    )


async def get_trial(s: AsyncSession, trial_id: int) -> Trial:
    t = await s.get(Trial, trial_id)
    if t is None:
        raise HTTPException(404, f"no trial {trial_id}")
    return t
