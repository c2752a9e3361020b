"""Trial rows to API models, creating trials (row + job), and the effective failure modes of a trial."""

from __future__ import annotations

import secrets
from collections import defaultdict
from collections.abc import Iterable, Sequence

from fastapi import HTTPException
from sqlalchemy import select
from sqlalchemy.ext.asyncio import AsyncSession

from server.api.schemas import FailureOut, TrialOut
from server.config import Settings
from server.db.models import FailureRecord, FailureSource, Job, JobKind, Trial, Verdict
from server.sim.tiers import sample_spec

MAX_SEED = 2**31 - 1


def effective_modes(records: Iterable[FailureRecord]) -> list[str]:
    """Automatic modes that no operator overrode, plus every operator entry (a confirmation repeats its mode)."""
    recs = list(records)
    overridden = {r.refers_to_id for r in recs if r.source == FailureSource.OPERATOR and r.verdict == Verdict.OVERRIDE}
    modes = {r.mode for r in recs if r.source == FailureSource.AUTO and r.id not in overridden}
    modes |= {r.mode for r in recs if r.source == FailureSource.OPERATOR}
    return sorted(modes)


async def modes_for(s: AsyncSession, trial_ids: Sequence[int]) -> dict[int, list[str]]:
    if not trial_ids:
        return {}
    by: dict[int, list[FailureRecord]] = defaultdict(list)
    ids = list(trial_ids)
    for i in range(0, len(ids), 500):  # bounded IN lists: both databases cap bound parameters
        chunk = ids[i:i + 500]
        for r in (await s.scalars(select(FailureRecord).where(FailureRecord.trial_id.in_(chunk)))).all():
            by[r.trial_id].append(r)
    return {tid: effective_modes(by.get(tid, [])) for tid in trial_ids}


def trial_out(t: Trial, modes: list[str]) -> TrialOut:
    j = t.job
    return TrialOut(id=t.id, status=j.status.value, tier=t.tier, knot=t.knot, tightness=t.tightness,
                    position=t.position, separation=t.separation, seed=t.seed, policy=t.policy,
                    perception=t.perception, backend=t.backend, time_cap_s=t.time_cap_s, batch_id=t.batch_id,
                    created_at=t.created_at, started_at=j.started_at, finished_at=j.finished_at, attempt=j.attempt,
                    error=j.error, cancel_requested=j.cancel_requested, actions=t.actions,
                    current_primitive=t.current_primitive, clock_s=t.clock_s, result=t.result, failure_modes=modes)


def failure_out(r: FailureRecord) -> FailureOut:
    return FailureOut(id=r.id, mode=r.mode, source=r.source.value, note=r.note,
                      author=r.author.username if r.author else None, refers_to=r.refers_to_id,
                      verdict=r.verdict.value if r.verdict else None, created_at=r.created_at)


def new_trial(settings: Settings, spec: dict, *, user_id: int | None, batch_id: int | None = None,
              priority: int = 0) -> Trial:
    """A queued trial and its job from a validated spec (``TrialCreate`` fields)."""
    backend = spec.get("backend") or settings.backend
    if backend == "robot" and settings.backend != "robot":
        raise HTTPException(409, "no robot is attached to this service: start it with --backend robot "
                                 "to queue robot trials")
    seed = spec.get("seed")
    if seed is None:
        seed = secrets.randbelow(MAX_SEED)
    kind = JobKind.SIM_TRIAL if backend == "sim" else JobKind.ROBOT_TRIAL
    run = {"tier": spec["tier"], "seed": seed, "policy": spec.get("policy", "sgtm1"),
           "perception": spec.get("perception", "classical"), "backend": backend,
           "time_cap_s": spec.get("time_cap_s"), **{k: spec.get(k) for k in SCENE_KEYS}}
    job = Job(kind=kind, priority=priority, params={"spec": run},
              max_attempts=settings.sim_max_attempts if kind == JobKind.SIM_TRIAL else 1)
    return Trial(job=job, batch_id=batch_id, created_by=user_id, **{k: v for k, v in run.items()
                                                                   if k not in SCENE_KEYS}, **resolved_scene(run))


SCENE_KEYS = ("knot", "tightness", "position", "separation")


def resolved_scene(spec: dict) -> dict:
    """The knot configuration a (tier, seed) stands for, with the given overrides: what the trial row shows and
    the tables group by. The worker gets the spec as given, so it builds exactly this scene."""
    s = sample_spec(spec["tier"], spec["seed"], **{k: spec.get(k) for k in SCENE_KEYS})
    kinds = sorted({k.kind for k in s.knots})
    return {"knot": "+".join(kinds) or None, "tightness": s.knots[0].tightness if s.knots else None,
            "position": s.position if s.tier == 1 else None, "separation": s.separation if s.tier == 2 else None}


async def get_trial(s: AsyncSession, trial_id: int) -> Trial:
    t = await s.get(Trial, trial_id)
    if t is None:
        raise HTTPException(404, f"no trial {trial_id}")
    return t
