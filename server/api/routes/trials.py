"""Trials: launch, list, read, cancel; their event log (JSON or a resumable SSE stream) and failure modes."""

from __future__ import annotations

import asyncio
import json
import re
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.responses import StreamingResponse
from fastapi.sse import format_sse_event
from sqlalchemy import select

from server.api.deps import Db, Digits, IdPath, Operator, Viewer, bearer, principal, services
from server.api.job_control import cancel
from server.api.quotas import admit_jobs, check_time_cap
from server.api.schemas import MAX_INT, EventOut, FailureCreate, FailureOut, TrialCreate, TrialOut, TrialPage
from server.api.trial_views import failure_out, get_trial, trial_out
from server.db.models import EventRecord, FailureRecord, FailureSource, Job, Role, Trial, Verdict
from server.db.trial_queries import STATUSES, TrialFilters, modes_for, page_of_trials
from server.jobs.launch import new_trial, perception_models

router = APIRouter(prefix="/trials", tags=["trials"])
SSE_KEEPALIVE_S = 15.0
SSE_REAUTH_S = 5.0


@router.post("", response_model=TrialOut, status_code=201, summary="Queue a trial")
async def create_trial(body: TrialCreate, request: Request, p: Operator, s: Db) -> TrialOut:
    svc = services(request)
    check_time_cap(svc.settings, body.time_cap_s)
    models = await perception_models(svc.sm, svc.settings, body.perception)
    trial = new_trial(svc.settings, body.model_dump(), user_id=p.id, models=models)
    s.add(trial)
    await s.flush()
    await admit_jobs(s, svc.settings, p.id, 1)
    await s.commit()
    if svc.runner is not None:
        svc.runner.wake()
    trial = await get_trial(s, trial.id)
    return trial_out(trial, [])


@router.get("", response_model=TrialPage, summary="List trials, newest first")
async def list_trials(
    request: Request,
    p: Viewer,
    status: Annotated[str | None, Query(description=f"one of {', '.join(STATUSES)}")] = None,
    tier: Annotated[int | None, Digits, Query(ge=0, le=2)] = None,
    batch: Annotated[int | None, Digits, Query(ge=1, le=MAX_INT)] = None,
    limit: Annotated[int, Digits, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Digits, Query(ge=0, le=MAX_INT)] = 0,
) -> Response:
    try:
        f = TrialFilters(status=status, tier=tier, batch=batch)
    except ValueError as e:
        raise HTTPException(422, f"status: {e}") from None
    svc = services(request)

    async def build() -> bytes:
        async with svc.sm() as s:
            return await _trial_page(s, f, limit, offset)

    body = await svc.responses.get_or_build(f"trials?{status}&{tier}&{batch}&{limit}&{offset}", build)
    return Response(body, media_type="application/json")


async def _trial_page(s, f: TrialFilters, limit: int, offset: int) -> bytes:
    rows, total = await page_of_trials(s, f, limit, offset)
    modes = await modes_for(s, [t.id for t in rows])
    return (
        TrialPage(items=[trial_out(t, modes[t.id]) for t in rows], total=total or 0, limit=limit, offset=offset)
        .model_dump_json()
        .encode()
    )


@router.get("/{trial_id}", response_model=TrialOut)
async def read_trial(trial_id: IdPath, p: Viewer, s: Db) -> TrialOut:
    t = await get_trial(s, trial_id)
    return trial_out(t, (await modes_for(s, [t.id]))[t.id])


@router.post(
    "/{trial_id}/cancel",
    response_model=TrialOut,
    summary="Cancel: queued at once, running at the next safe point (the robot performs its safe stop)",
)
async def cancel_trial(trial_id: IdPath, request: Request, p: Operator, s: Db) -> TrialOut:
    t = await get_trial(s, trial_id)
    await cancel(s, request, t.job, f"trial {trial_id}")
    t = await get_trial(s, trial_id)
    return trial_out(t, (await modes_for(s, [t.id]))[t.id])


# ---------------------------------------------------------------------- events
def _event_out(e: EventRecord) -> EventOut:
    return EventOut(
        id=e.id, attempt=e.attempt, seq=e.seq, type=e.type, t=e.t, payload=e.payload, created_at=e.created_at
    )


def _sse(e: EventRecord) -> bytes:
    return format_sse_event(data_str=_event_out(e).model_dump_json(), event=e.type, id=str(e.id))


@router.get(
    "/{trial_id}/events",
    response_model=list[EventOut],
    summary="The trial's events: JSON, or server-sent events with Accept: text/event-stream",
    responses={200: {"content": {"text/event-stream": {}}}},
)
async def trial_events(
    trial_id: IdPath,
    request: Request,
    p: Viewer,
    after: Annotated[int, Digits, Query(ge=0, le=MAX_INT, description="only events with id > after")] = 0,
    type: Annotated[str | None, Query(pattern=r"^[a-z_]{1,32}$")] = None,
    limit: Annotated[int, Digits, Query(ge=1, le=10000)] = 1000,
    last_event_id: Annotated[str | None, Header(alias="Last-Event-ID")] = None,
):
    # No request-scoped session here: a stream lives as long as the trial and must not hold a connection.
    svc = services(request)
    if last_event_id is not None:
        if not re.fullmatch(r"[0-9]{1,10}", last_event_id.strip()) or int(last_event_id) > MAX_INT:
            raise HTTPException(422, "Last-Event-ID: must be the id of an earlier event (a non-negative integer)")
        after = max(after, int(last_event_id))
    async with svc.sm() as s:
        await get_trial(s, trial_id)
        if "text/event-stream" not in request.headers.get("accept", ""):
            q = select(EventRecord).where(EventRecord.trial_id == trial_id, EventRecord.id > after)
            if type is not None:
                q = q.where(EventRecord.type == type)
            rows = (await s.scalars(q.order_by(EventRecord.id).limit(limit))).all()
            return [_event_out(e) for e in rows]
    return StreamingResponse(
        _stream(request, trial_id, after, type),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


async def _stream(request: Request, trial_id: int, after: int, type_: str | None) -> AsyncIterator[bytes]:
    """Events past ``after`` as they are committed; ends with an ``end`` event once the trial is finished and
    everything has been sent. Each event's id is its row id, so a reconnect resumes with Last-Event-ID. The
    caller's credentials are checked again every few seconds: a revoked token ends the stream."""
    svc = services(request)
    loop = asyncio.get_running_loop()
    last_sent = last_auth = loop.time()
    yield format_sse_event(retry=2000, comment="sgtm trial events")
    while True:
        if loop.time() - last_auth > SSE_REAUTH_S:
            try:
                await principal(request, await bearer(request))
            except HTTPException:
                yield format_sse_event(event="end", data_str=json.dumps({"status": None, "reason": "unauthorized"}))
                return
            last_auth = loop.time()
        seen = svc.bus.version(trial_id)
        async with svc.sm() as s:
            # the status first: if it says finished, every event was committed before it
            status = await s.scalar(select(Job.status).join(Trial, Trial.job_id == Job.id).where(Trial.id == trial_id))
            q = select(EventRecord).where(EventRecord.trial_id == trial_id, EventRecord.id > after)
            if type_ is not None:
                q = q.where(EventRecord.type == type_)
            rows = (await s.scalars(q.order_by(EventRecord.id).limit(500))).all()
        for e in rows:
            yield _sse(e)
            after = e.id
        if rows:
            last_sent = loop.time()
            continue
        if status is None or status.finished:
            yield format_sse_event(
                event="end", data_str=json.dumps({"status": status.value if status else None}), id=str(after)
            )
            return
        if await request.is_disconnected():
            return
        if loop.time() - last_sent > SSE_KEEPALIVE_S:
            yield format_sse_event(comment="keepalive")
            last_sent = loop.time()
        await svc.bus.wait(trial_id, timeout=1.0, seen=seen)


# ---------------------------------------------------------------------- failure modes
@router.get("/{trial_id}/failures", response_model=list[FailureOut])
async def list_failures(trial_id: IdPath, p: Viewer, s: Db) -> list[FailureOut]:
    await get_trial(s, trial_id)
    rows = (
        await s.scalars(select(FailureRecord).where(FailureRecord.trial_id == trial_id).order_by(FailureRecord.id))
    ).all()
    return [failure_out(r) for r in rows]


@router.post(
    "/{trial_id}/failures",
    response_model=FailureOut,
    status_code=201,
    summary="Log a failure mode A–F (optionally confirming or overriding an automatic record)",
)
async def add_failure(trial_id: IdPath, body: FailureCreate, p: Operator, s: Db) -> FailureOut:
    await get_trial(s, trial_id)
    if body.refers_to is not None:
        ref = await s.get(FailureRecord, body.refers_to)
        if ref is None or ref.trial_id != trial_id or ref.source != FailureSource.AUTO:
            raise HTTPException(422, f"refers_to: no automatic failure record {body.refers_to} on trial {trial_id}")
        if body.verdict == "confirm" and body.mode != ref.mode:
            raise HTTPException(
                422, f"mode: confirming record {ref.id} means mode {ref.mode}; use verdict=override to change it"
            )
    rec = FailureRecord(
        trial_id=trial_id,
        mode=body.mode,
        source=FailureSource.OPERATOR,
        note=body.note,
        author_id=p.id,
        refers_to_id=body.refers_to,
        verdict=Verdict(body.verdict) if body.verdict else None,
    )
    s.add(rec)
    await s.commit()
    await s.refresh(rec, ["author"])
    return failure_out(rec)


@router.delete(
    "/{trial_id}/failures/{failure_id}", status_code=204, summary="Delete an operator entry (its author or an admin)"
)
async def delete_failure(trial_id: IdPath, failure_id: IdPath, p: Operator, s: Db) -> Response:
    rec = await s.get(FailureRecord, failure_id)
    if rec is None or rec.trial_id != trial_id:
        raise HTTPException(404, f"no failure record {failure_id} on trial {trial_id}")
    if rec.source == FailureSource.AUTO:
        raise HTTPException(409, "automatic records stay; override one with an operator entry instead")
    if rec.author_id != p.id and not p.role.allows(Role.ADMIN):
        raise HTTPException(403, "only its author or an admin may delete this entry")
    await s.delete(rec)
    await s.commit()
    return Response(status_code=204)
