"""The trial queries every reader shares (API, dashboard pages, metrics, batches): filtering, paging, the
effective failure modes, and the finished trials the paper's tables are scored from."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from sqlalchemy import Select, func, select
from sqlalchemy.ext.asyncio import AsyncSession

from server.db.models import FailureRecord, FailureSource, Job, JobStatus, Trial, Verdict

STATUSES = tuple(s.value for s in JobStatus)
IN_CHUNK = 500  # bounded IN lists: both databases cap bound parameters


@dataclass(frozen=True)
class TrialFilters:
    """Which trials a list or a table covers; None means any."""

    status: str | None = None
    tier: int | None = None
    policy: str | None = None
    perception: str | None = None
    backend: str | None = None
    batch: int | None = None

    def __post_init__(self) -> None:
        if self.status is not None and self.status not in STATUSES:
            raise ValueError(f"unknown status {self.status!r}; choose from {', '.join(STATUSES)}")

    def select(self) -> Select:
        q = select(Trial).join(Job, Trial.job_id == Job.id)
        if self.status is not None:
            q = q.where(Job.status == JobStatus(self.status))
        for col, v in (
            (Trial.tier, self.tier),
            (Trial.policy, self.policy),
            (Trial.perception, self.perception),
            (Trial.backend, self.backend),
            (Trial.batch_id, self.batch),
        ):
            if v is not None:
                q = q.where(col == v)
        return q


async def page_of_trials(s: AsyncSession, f: TrialFilters, limit: int, offset: int) -> tuple[list[Trial], int]:
    """One page of the filtered trials, newest first, and how many match in all."""
    q = f.select()
    total = await s.scalar(select(func.count()).select_from(q.order_by(None).subquery())) or 0
    rows = (await s.scalars(q.order_by(Trial.id.desc()).limit(limit).offset(offset))).all()
    return list(rows), total


def effective_modes(records: Iterable[FailureRecord]) -> list[str]:
    """Automatic modes that no operator overrode, plus every operator entry (a confirmation repeats its mode)."""
    recs = list(records)
    overridden = {r.refers_to_id for r in recs if r.source == FailureSource.OPERATOR and r.verdict == Verdict.OVERRIDE}
    modes = {r.mode for r in recs if r.source == FailureSource.AUTO and r.id not in overridden}
    modes |= {r.mode for r in recs if r.source == FailureSource.OPERATOR}
    return sorted(modes)


async def modes_for(s: AsyncSession, trial_ids: Sequence[int]) -> dict[int, list[str]]:
    """The effective failure modes of each trial."""
    if not trial_ids:
        return {}
    by: dict[int, list[FailureRecord]] = defaultdict(list)
    ids = list(trial_ids)
    for i in range(0, len(ids), IN_CHUNK):
        chunk = ids[i : i + IN_CHUNK]
        for r in (await s.scalars(select(FailureRecord).where(FailureRecord.trial_id.in_(chunk)))).all():
            by[r.trial_id].append(r)
    return {tid: effective_modes(by.get(tid, [])) for tid in trial_ids}


async def scored_rows(s: AsyncSession, f: TrialFilters) -> list[dict]:
    """(spec, result) rows of the finished trials ``f`` covers, with the effective failure modes in place of the
    automatic ones: what the paper's tables are computed from."""
    q = f.select().where(Job.status == JobStatus.SUCCEEDED, Trial.result.is_not(None))
    trials = (await s.scalars(q)).all()
    modes = await modes_for(s, [t.id for t in trials])
    return [
        {"spec": {"tier": t.tier, "tightness": t.tightness}, "result": {**t.result, "failure_modes": modes[t.id]}}
        for t in trials
    ]
