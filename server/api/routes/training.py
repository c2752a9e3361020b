"""Training runs: launch a network's training on a label set (operator and up), follow its progress (JSON, or a
server-sent stream of each step and epoch), cancel it, and resume a cancelled or failed run from its checkpoint."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import StreamingResponse
from fastapi.sse import format_sse_event
from sqlalchemy import func, or_, select, update
from sqlalchemy.ext.asyncio import AsyncSession

from server.api.deps import Db, IdPath, Operator, Viewer, bearer, principal, services
from server.api.job_control import cancel
from server.api.quotas import admit_jobs
from server.api.training_schemas import TrainingRunCreate, TrainingRunOut
from server.db.models import Image, Job, JobKind, JobStatus, LabelSet, ModelEntry, SuggestionSource, TrainingRun, User
from server.jobs.train_job import bus_key

router = APIRouter(prefix="/training-runs", tags=["training"])
SSE_KEEPALIVE_S = 15.0
SSE_REAUTH_S = 5.0
RESUMABLE = (JobStatus.CANCELLED, JobStatus.FAILED, JobStatus.INTERRUPTED)


async def _get(s: AsyncSession, run_id: int) -> TrainingRun:
    run = await s.get(TrainingRun, run_id)
    if run is None:
        raise HTTPException(404, f"training run {run_id} does not exist")
    return run


async def _out(s: AsyncSession, run: TrainingRun) -> TrainingRunOut:
    model_id = await s.scalar(select(ModelEntry.id).where(ModelEntry.training_run_id == run.id))
    author = await s.scalar(select(User.username).where(User.id == run.created_by)) if run.created_by else None
    job = run.job
    return TrainingRunOut(
        id=run.id,
        job_id=job.id,
        status=job.status.value,
        role=run.role,
        arch=run.arch,
        label_set_id=run.label_set_id,
        params=run.params,
        progress=run.progress,
        history=run.history,
        dataset_hash=run.dataset_hash,
        model_id=model_id,
        error=job.error,
        created_by=author,
        created_at=run.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
    )


async def _trainable(s: AsyncSession, set_id: int) -> int:
    """Images of the set that a run can learn from: labelled by a person, or carrying the simulator's truth."""
    q = select(func.count()).where(
        Image.label_set_id == set_id,
        or_(Image.annotation.is_not(None), Image.suggestion_source == SuggestionSource.SIM),
    )
    return int(await s.scalar(q) or 0)


@router.post("", response_model=TrainingRunOut, status_code=201, summary="Train a perception network on a label set")
async def create_run(body: TrainingRunCreate, request: Request, p: Operator, s: Db) -> TrainingRunOut:
    ls = await s.get(LabelSet, body.label_set_id)
    if ls is None:
        raise HTTPException(422, f"label_set_id: label set {body.label_set_id} does not exist")
    if ls.job is not None and not ls.job.status.finished:
        raise HTTPException(409, f"label set {ls.id} ({ls.name!r}) is still being generated")
    if not await _trainable(s, ls.id):
        raise HTTPException(
            422, f"label_set_id: label set {ls.id} ({ls.name!r}) has no labelled images (and no simulator truth)"
        )
    params = body.model_dump(exclude={"role", "arch", "label_set_id"})
    job = Job(kind=JobKind.TRAIN, params={"training": params}, max_attempts=services(request).settings.sim_max_attempts)
    run = TrainingRun(
        job=job,
        role=body.role,
        arch=str(body.arch),
        label_set_id=ls.id,
        params=params,
        progress={"epoch": 0, "epochs": body.epochs, "step": 0, "total_steps": None, "loss": None},
        history=[],
        created_by=p.id,
    )
    s.add(run)
    await s.flush()
    await admit_jobs(s, services(request).settings, p.id, 1)
    await s.commit()
    runner = services(request).runner
    if runner is not None:
        runner.wake()
    return await _out(s, await _get(s, run.id))


@router.get("", response_model=list[TrainingRunOut], summary="Training runs, newest first")
async def list_runs(p: Viewer, s: Db) -> list[TrainingRunOut]:
    runs = (await s.scalars(select(TrainingRun).order_by(TrainingRun.id.desc()).limit(200))).all()
    return [await _out(s, r) for r in runs]


@router.get(
    "/{run_id}",
    response_model=TrainingRunOut,
    summary="A run: JSON, or server-sent events of its progress with Accept: text/event-stream",
    responses={200: {"content": {"text/event-stream": {}}}},
)
async def read_run(run_id: IdPath, request: Request, p: Viewer):
    svc = services(request)
    async with svc.sm() as s:
        out = await _out(s, await _get(s, run_id))
    if "text/event-stream" not in request.headers.get("accept", ""):
        return out
    return StreamingResponse(
        _stream(request, run_id), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
    )


async def _stream(request: Request, run_id: int) -> AsyncIterator[bytes]:
    """The run as JSON each time it changes (``progress`` events), then ``end`` once its job has finished."""
    svc = services(request)
    loop = asyncio.get_running_loop()
    last_sent = last_auth = loop.time()
    last: str | None = None
    yield format_sse_event(retry=2000, comment="sgtm training run")
    while True:
        if loop.time() - last_auth > SSE_REAUTH_S:
            try:
                await principal(request, await bearer(request))
            except HTTPException:
                yield format_sse_event(event="end", data_str=json.dumps({"status": None, "reason": "unauthorized"}))
                return
            last_auth = loop.time()
        seen = svc.bus.version(bus_key(run_id))
        async with svc.sm() as s:
            out = await _out(s, await _get(s, run_id))
        body = out.model_dump_json()
        if body != last:
            yield format_sse_event(event="progress", data_str=body)
            last, last_sent = body, loop.time()
        if JobStatus(out.status).finished:
            yield format_sse_event(event="end", data_str=json.dumps({"status": out.status}))
            return
        if await request.is_disconnected():
            return
        if loop.time() - last_sent > SSE_KEEPALIVE_S:
            yield format_sse_event(comment="keepalive")
            last_sent = loop.time()
        await svc.bus.wait(bus_key(run_id), timeout=1.0, seen=seen)


@router.post("/{run_id}/cancel", response_model=TrainingRunOut, summary="Stop a run (it keeps its checkpoint)")
async def cancel_run(run_id: IdPath, request: Request, p: Operator, s: Db) -> TrainingRunOut:
    run = await _get(s, run_id)
    await cancel(s, request, run.job, f"training run {run_id}")
    return await _out(s, await _get(s, run_id))


@router.post("/{run_id}/resume", response_model=TrainingRunOut, summary="Queue a stopped run again: it resumes")
async def resume_run(run_id: IdPath, request: Request, p: Operator, s: Db) -> TrainingRunOut:
    run = await _get(s, run_id)
    if run.job.status not in RESUMABLE:
        raise HTTPException(409, f"training run {run_id} is {run.job.status.value}; only a stopped run resumes")
    res = await s.execute(
        update(Job)
        .where(Job.id == run.job_id, Job.status.in_(RESUMABLE))
        .values(
            status=JobStatus.QUEUED,
            error=None,
            finished_at=None,
            worker_id=None,
            heartbeat_at=None,
            cancel_requested=False,
            max_attempts=Job.attempt + 1,
        )
        .execution_options(synchronize_session=False)
    )
    if getattr(res, "rowcount", 1) != 1:
        raise HTTPException(409, f"training run {run_id} changed meanwhile; reload it")
    await s.commit()
    runner = services(request).runner
    if runner is not None:
        runner.wake()
    s.expire_all()
    return await _out(s, await _get(s, run_id))
