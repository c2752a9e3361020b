"""The queue on both databases: concurrent claimers take each job exactly once; crash recovery follows the
rules (robot trials interrupted and never retried, simulated trials requeued while attempts remain)."""

from __future__ import annotations

import asyncio
from datetime import timedelta

import pytest
from sqlalchemy import select

from server.db.base import utcnow
from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.db.models import Job, JobKind, JobStatus
from server.jobs import store
from tests.helpers.db import ONLY_SQLITE

DEAD_LOCAL = f"{__import__('socket').gethostname()}:999999"  # no such pid here


async def _setup(url: str):
    await upgrade_async(url)
    engine = make_engine(url)
    return engine, make_sessionmaker(engine)


def test_concurrent_claimers_take_each_job_exactly_once(db_url: str) -> None:
    async def go() -> list[int]:
        engine, sm = await _setup(db_url)
        try:
            async with sm() as s:
                s.add_all([Job(kind=JobKind.SIM_TRIAL) for _ in range(5)])
                s.add(Job(kind=JobKind.ROBOT_TRIAL))
                await s.commit()

            async def claimer(i: int) -> list[int]:
                got = []
                while (j := await store.claim(sm, JobKind.SIM_TRIAL, f"w{i}")) is not None:
                    got.append(j)
                return got

            results = await asyncio.gather(*(claimer(i) for i in range(8)))
            async with sm() as s:
                jobs = (await s.scalars(select(Job).order_by(Job.id))).all()
                assert [j.status for j in jobs] == [JobStatus.RUNNING] * 5 + [JobStatus.QUEUED]
                assert all(j.attempt == 1 and j.heartbeat_at is not None for j in jobs[:5])
            return sorted(x for r in results for x in r)
        finally:
            await engine.dispose()

    claimed = asyncio.run(go())
    assert claimed == [1, 2, 3, 4, 5]


@ONLY_SQLITE
def test_claim_order_is_priority_then_age(db_url: str) -> None:
    async def go() -> list[int]:
        engine, sm = await _setup(db_url)
        try:
            async with sm() as s:
                s.add_all(
                    [
                        Job(kind=JobKind.SIM_TRIAL, priority=10),
                        Job(kind=JobKind.SIM_TRIAL, priority=0),
                        Job(kind=JobKind.SIM_TRIAL, priority=10),
                    ]
                )
                await s.commit()
            return [await store.claim(sm, JobKind.SIM_TRIAL, "w") for _ in range(4)]
        finally:
            await engine.dispose()

    assert asyncio.run(go()) == [2, 1, 3, None]


@pytest.mark.parametrize("policy", ["requeue", "interrupt"])
def test_recovery_rules_by_kind(db_url: str, policy: str) -> None:
    async def go() -> dict[int, tuple[JobStatus, str | None]]:
        engine, sm = await _setup(db_url)
        try:
            now = utcnow()
            async with sm() as s:
                s.add_all(
                    [
                        Job(
                            kind=JobKind.ROBOT_TRIAL,
                            status=JobStatus.RUNNING,
                            attempt=1,
                            worker_id=DEAD_LOCAL,
                            heartbeat_at=now,
                            max_attempts=1,
                        ),
                        Job(
                            kind=JobKind.SIM_TRIAL,
                            status=JobStatus.RUNNING,
                            attempt=1,
                            worker_id=DEAD_LOCAL,
                            heartbeat_at=now,
                        ),
                        Job(
                            kind=JobKind.SIM_TRIAL,
                            status=JobStatus.RUNNING,
                            attempt=2,
                            worker_id="otherhost:1",
                            heartbeat_at=now - timedelta(minutes=5),
                        ),  # stale heartbeat, attempts used up
                        Job(
                            kind=JobKind.SIM_TRIAL,
                            status=JobStatus.RUNNING,
                            attempt=1,
                            worker_id="otherhost:1",
                            heartbeat_at=now,
                        ),  # alive elsewhere: left alone
                    ]
                )
                await s.commit()
            rec = await store.recover(sm, stale_after_s=30, sim_policy=policy, sim_max_attempts=2)
            assert {r.job_id for r in rec} == {1, 2, 3}
            async with sm() as s:
                return {j.id: (j.status, j.error) for j in (await s.scalars(select(Job))).all()}
        finally:
            await engine.dispose()

    out = asyncio.run(go())
    assert out[1][0] == JobStatus.INTERRUPTED and "reset the cable and the robot" in out[1][1]
    assert out[2][0] == (JobStatus.QUEUED if policy == "requeue" else JobStatus.INTERRUPTED)
    assert out[3][0] == JobStatus.INTERRUPTED
    assert out[4][0] == JobStatus.RUNNING


def test_recovery_keeps_an_operators_cancel_and_finish_respects_the_owner(db_url: str) -> None:
    async def go() -> None:
        engine, sm = await _setup(db_url)
        try:
            async with sm() as s:
                s.add(
                    Job(
                        kind=JobKind.SIM_TRIAL,
                        status=JobStatus.RUNNING,
                        attempt=1,
                        worker_id=DEAD_LOCAL,
                        heartbeat_at=utcnow(),
                        cancel_requested=True,
                    )
                )
                s.add(Job(kind=JobKind.SIM_TRIAL))
                await s.commit()
            rec = await store.recover(sm, stale_after_s=30, sim_policy="requeue", sim_max_attempts=3)
            assert [(r.job_id, r.status) for r in rec] == [(1, JobStatus.CANCELLED)]
            # job 2 claimed by worker a, then (say) recovered and reclaimed by b: a's late finish changes nothing
            assert await store.claim(sm, JobKind.SIM_TRIAL, "a") == 2
            assert await store.heartbeat(sm, [2], "a") == {2}
            async with sm() as s:
                j = await s.get(Job, 2)
                j.worker_id = "b"
                await s.commit()
            assert await store.heartbeat(sm, [2], "a") == set()  # a learns it no longer owns the job
            assert not await store.finish(sm, 2, JobStatus.SUCCEEDED, wid="a")
            assert await store.finish(sm, 2, JobStatus.FAILED, "b's answer", wid="b")
            async with sm() as s:
                assert (await s.get(Job, 2)).status == JobStatus.FAILED
        finally:
            await engine.dispose()

    asyncio.run(go())


def test_heartbeat_must_be_well_inside_the_staleness_limit() -> None:
    from pydantic import ValidationError

    from server.config import Settings

    with pytest.raises(ValidationError, match="heartbeat_s"):
        Settings(heartbeat_s=20, stale_after_s=30)


def test_a_label_sets_generation_is_requeued_under_either_policy(db_url: str) -> None:
    """Generation resumes where it stopped (it skips stored frames), so a dead worker's job is queued again even
    where simulated trials are interrupted; once its attempts are spent it is interrupted."""

    async def go() -> list[JobStatus]:
        engine, sm = await _setup(db_url)
        try:
            async with sm() as s:
                for attempt in (1, 2):
                    s.add(
                        Job(
                            kind=JobKind.LABEL_SET,
                            status=JobStatus.RUNNING,
                            attempt=attempt,
                            worker_id=DEAD_LOCAL,
                            heartbeat_at=utcnow(),
                        )
                    )
                await s.commit()
            await store.recover(sm, stale_after_s=30, sim_policy="interrupt", sim_max_attempts=2)
            async with sm() as s:
                return [j.status for j in (await s.scalars(select(Job).order_by(Job.id))).all()]
        finally:
            await engine.dispose()

    assert asyncio.run(go()) == [JobStatus.QUEUED, JobStatus.INTERRUPTED]


def test_the_database_allows_one_running_robot_trial_across_workers(db_url: str) -> None:
    async def go() -> None:
        engine, sm = await _setup(db_url)
        try:
            async with sm() as s:
                s.add_all([Job(kind=JobKind.ROBOT_TRIAL) for _ in range(3)])
                await s.commit()
            # many robot workers race for the robot: exactly one wins, the rest see nothing to take
            got = await asyncio.gather(*(store.claim(sm, JobKind.ROBOT_TRIAL, f"robot-{i}@h:{i}") for i in range(6)))
            won = [j for j in got if j is not None]
            assert len(won) == 1
            assert await store.claim(sm, JobKind.ROBOT_TRIAL, "late@h:9") is None
            assert await store.claim(sm, JobKind.SIM_TRIAL, "sim@h:1") is None  # other kinds are unaffected
            assert await store.finish(sm, won[0], JobStatus.SUCCEEDED)
            nxt = await store.claim(sm, JobKind.ROBOT_TRIAL, "late@h:9")
            assert nxt is not None and nxt != won[0]
        finally:
            await engine.dispose()

    asyncio.run(go())


def test_a_named_worker_is_known_dead_on_its_host() -> None:
    import os

    assert store.worker_id("w1").startswith("w1@") and store.worker_id().count("@") == 0
    assert store._local_worker_dead("w1@" + DEAD_LOCAL)
    assert not store._local_worker_dead(store.worker_id("w1"))  # this process
    assert not store._local_worker_dead(f"w1@elsewhere:{os.getpid()}")
