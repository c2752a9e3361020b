"""Batches: the paper's protocol (N trials per tier over the tier's cells) as one group, with its progress and
tables."""

from __future__ import annotations

from collections import Counter

from fastapi import APIRouter, HTTPException, Request
from sqlalchemy import select

from server.api.deps import Db, IdPath, Operator, Viewer, services
from server.api.quotas import admit_jobs, check_batch_size, check_time_cap
from server.api.schemas import BatchCreate, BatchOut
from server.db.models import Batch, Job, JobStatus, Trial
from server.db.trial_queries import TrialFilters, scored_rows
from server.jobs.launch import new_trial, perception_models
from server.sgtm.protocol import protocol, tables

router = APIRouter(prefix="/batches", tags=["batches"])


async def _out(s, batch: Batch) -> BatchOut:
    rows = (
        await s.execute(
            select(Trial.id, Job.status)
            .join(Job, Trial.job_id == Job.id)
            .where(Trial.batch_id == batch.id)
            .order_by(Trial.id)
        )
    ).all()
    counts = Counter(st.value for _, st in rows)
    progress = {
        "total": len(rows),
        "finished": sum(JobStatus(k).finished * v for k, v in counts.items()),
        **{st.value: counts.get(st.value, 0) for st in JobStatus},
    }
    tab = await scored_rows(s, TrialFilters(batch=batch.id))
    return BatchOut(
        id=batch.id,
        params=batch.params,
        created_at=batch.created_at,
        progress=progress,
        trial_ids=[i for i, _ in rows],
        tables=tables(tab),
    )


@router.post("", response_model=BatchOut, status_code=201, summary="Queue the paper's protocol on the simulator")
async def create_batch(body: BatchCreate, request: Request, p: Operator, s: Db) -> BatchOut:
    svc = services(request)
    check_time_cap(svc.settings, body.time_cap_s)
    specs = protocol(sorted(body.tiers), body.per_tier, body.seed, body.policy, body.perception, body.time_cap_s)
    check_batch_size(svc.settings, len(specs))
    models = await perception_models(svc.sm, svc.settings, body.perception)
    batch = Batch(params={**body.model_dump(), "backend": "sim"}, created_by=p.id)
    s.add(batch)
    await s.flush()
    for spec in specs:
        s.add(
            new_trial(
                svc.settings,
                {**spec.to_dict(), "backend": "sim"},
                user_id=p.id,
                batch_id=batch.id,
                priority=svc.settings.batch_priority,
                models=models,
            )
        )
    await s.flush()
    await admit_jobs(s, svc.settings, p.id, len(specs))
    await s.commit()
    if svc.runner is not None:
        svc.runner.wake()
    return await _out(s, batch)


@router.get("/{batch_id}", response_model=BatchOut)
async def read_batch(batch_id: IdPath, p: Viewer, s: Db) -> BatchOut:
    batch = await s.get(Batch, batch_id)
    if batch is None:
        raise HTTPException(404, f"no batch {batch_id}")
    return await _out(s, batch)
