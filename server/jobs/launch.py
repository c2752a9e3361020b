"""Queueing a trial: its row and its job from a validated spec, with the scene its (tier, seed) stands for."""

from __future__ import annotations

import secrets

from sqlalchemy.ext.asyncio import async_sessionmaker

from server.config import Settings
from server.core import SCENE_FIELDS, sample_spec
from server.db.models import Job, JobKind, Trial

MAX_SEED = 2**31 - 1
PERCEPTION_MODELS = "perception_models"  # in a job's spec: the learned backend's model files, as launched


class LaunchRefused(Exception):
    """The service cannot run this trial as asked (the API answers 409 with the message)."""


async def perception_models(sm: async_sessionmaker, settings: Settings, perception: str) -> dict | None:
    """For the learned backend, the registry's active model of each role it needs, fixed at launch so a trial
    runs (and records) the models it was queued with; None for the other backends."""
    from server.jobs.model_registry import active_refs
    from server.vision.backends import LearnedConfig, LearnedPerception

    if perception != LearnedPerception.name:
        return None
    refs = await active_refs(sm, settings.data_dir)
    missing = [r.value for r in LearnedConfig().roles() if r not in refs]
    if missing:
        raise LaunchRefused(
            f"no active {' or '.join(missing)} model for learned perception: train one (sgtm train, or POST "
            f"/api/training-runs) and activate it"
        )
    return {r.value: ref.to_dict() for r, ref in refs.items()}


def new_trial(
    settings: Settings,
    spec: dict,
    *,
    user_id: int | None,
    batch_id: int | None = None,
    priority: int = 0,
    models: dict | None = None,
) -> Trial:
    """A queued trial and its job from a validated spec (``TrialCreate`` fields); ``models`` from
    ``perception_models``."""
    backend = spec.get("backend") or settings.backend
    if backend == "robot" and settings.backend != "robot":
        raise LaunchRefused("no robot is attached to this service: start it with --backend robot to queue robot trials")
    seed = spec.get("seed")
    if seed is None:
        seed = secrets.randbelow(MAX_SEED)
    kind = JobKind.SIM_TRIAL if backend == "sim" else JobKind.ROBOT_TRIAL
    run = {
        "tier": spec["tier"],
        "seed": seed,
        "policy": spec.get("policy", "sgtm1"),
        "perception": spec.get("perception", "classical"),
        "backend": backend,
        "time_cap_s": spec.get("time_cap_s"),
        **{k: spec.get(k) for k in SCENE_FIELDS},
    }
    job = Job(
        kind=kind,
        priority=priority,
        params={"spec": {**run, PERCEPTION_MODELS: models} if models else run},
        max_attempts=settings.sim_max_attempts if kind == JobKind.SIM_TRIAL else 1,
    )
    return Trial(
        job=job,
        batch_id=batch_id,
        created_by=user_id,
        **{k: v for k, v in run.items() if k not in SCENE_FIELDS},
        **resolved_scene(run),
    )


def resolved_scene(spec: dict) -> dict:
    """The knot configuration a (tier, seed) stands for, with the given overrides: what the trial row shows and
    the tables group by. The worker gets the spec as given, so it builds exactly this scene."""
    return sample_spec(spec["tier"], spec["seed"], **{k: spec.get(k) for k in SCENE_FIELDS}).cells()
