"""The paper's per-tier tables over all finished trials, filterable by tier, policy, perception and backend."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from sqlalchemy import select

from server.api.deps import Db, Viewer
from server.api.trial_views import modes_for
from server.db.models import Job, JobStatus, Trial
from server.sgtm.protocol import tables

router = APIRouter(tags=["metrics"])


async def table_rows(s, q) -> list[dict]:
    """(spec, result) rows of finished trials, with the effective failure modes in place of the automatic."""
    trials = (await s.scalars(q.where(Job.status == JobStatus.SUCCEEDED, Trial.result.is_not(None)))).all()
    modes = await modes_for(s, [t.id for t in trials])
    return [{"spec": {"tier": t.tier, "tightness": t.tightness},
             "result": {**t.result, "failure_modes": modes[t.id]}} for t in trials]


@router.get("/metrics", summary="The paper's tables (rates with Wilson 95 % intervals, means, failure counts)")
async def metrics(p: Viewer, s: Db, tier: Annotated[int | None, Query(ge=0, le=2)] = None,
                  policy: Annotated[str | None, Query(max_length=32)] = None,
                  perception: Annotated[str | None, Query(max_length=32)] = None,
                  backend: Annotated[str | None, Query(pattern="^(sim|robot)$")] = None) -> dict:
    q = select(Trial).join(Job, Trial.job_id == Job.id)
    for col, v in ((Trial.tier, tier), (Trial.policy, policy), (Trial.perception, perception),
                   (Trial.backend, backend)):
        if v is not None:
            q = q.where(col == v)
    rows = await table_rows(s, q)
    return {"filters": {"tier": tier, "policy": policy, "perception": perception, "backend": backend},
            "trials": len(rows), "tables": tables(rows)}
