"""The paper's per-tier tables over all finished trials, filterable by tier, policy, perception and backend."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from server.api.deps import Db, Digits, Viewer
from server.db.trial_queries import TrialFilters, scored_rows
from server.sgtm.protocol import tables

router = APIRouter(tags=["metrics"])


@router.get("/metrics", summary="The paper's tables (rates with Wilson 95 % intervals, means, failure counts)")
async def metrics(
    p: Viewer,
    s: Db,
    tier: Annotated[int | None, Digits, Query(ge=0, le=2)] = None,
    policy: Annotated[str | None, Query(max_length=32)] = None,
    perception: Annotated[str | None, Query(max_length=32)] = None,
    backend: Annotated[str | None, Query(pattern="^(sim|robot)$")] = None,
) -> dict:
    rows = await scored_rows(s, TrialFilters(tier=tier, policy=policy, perception=perception, backend=backend))
    return {
        "filters": {"tier": tier, "policy": policy, "perception": perception, "backend": backend},
        "trials": len(rows),
        "tables": tables(rows),
    }
