"""Trials as the runner leaves them, for API tests that run without a runner."""

from __future__ import annotations

from server.jobs.ingest import TrialIngest
from server.sgtm.metrics import TrialResult
from tests.helpers.api import Api


def trial_result(tier: int, untangled: bool, modes: list[str]) -> dict:
    return TrialResult(
        tier=tier,
        untangled=untangled,
        untangled_at_end=untangled,
        terminated=untangled,
        termination_correct=untangled,
        false_termination=False,
        actions=4,
        time_to_untangle_s=50.0 if untangled else None,
        time_to_terminate_s=80.0 if untangled else None,
        knots_initial=1,
        knots_untangled=int(untangled),
        time_to_untangle_knots_s=[50.0] if untangled else [],
        duration_s=80.0,
        wall_s=90.0,
        reason="terminated" if untangled else "time_cap",
        failure_modes=modes,
    ).to_dict()


async def finish_trial(api: Api, trial_id: int, result: dict) -> None:
    """End a queued trial as the runner would: ingest its final event, then mark the job succeeded."""
    from sqlalchemy import select, update

    from server.db.models import Job, JobStatus, Trial
    from server.jobs import store

    svc = api.app.state.services
    async with svc.sm() as s:  # claimed by a worker "test", as the runner would
        job_id = await s.scalar(select(Trial.job_id).where(Trial.id == trial_id))
        await s.execute(
            update(Job).where(Job.id == job_id).values(status=JobStatus.RUNNING, worker_id="test", attempt=1)
        )
        await s.commit()
    ing = TrialIngest(svc.sm, svc.bus, svc.settings.data_dir, trial_id, 1)
    await ing.event({"type": "trial_started", "seq": 0, "t": 0.0, "config": {}, "cap_s": 900})
    await ing.event({"type": "trial_finished", "seq": 1, "t": 80.0, "reason": result["reason"], "result": result})
    assert await store.finish(svc.sm, job_id, JobStatus.SUCCEEDED, wid="test")
