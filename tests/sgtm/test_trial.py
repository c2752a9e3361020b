"""The trial runner on the simulator: numbered events, cancellation at a safe point, the time cap."""

import asyncio

import pytest

from server.core import TrialSpec
from server.jobs.composition import TrialSinks, run_sim_trial


def test_cancel_stops_at_the_next_safe_point_and_keeps_the_events():
    cancel = asyncio.Event()

    def on_event(ev):
        if ev.type == "action_started":
            cancel.set()

    async def go():
        return await run_sim_trial(
            TrialSpec(tier=0, seed=2, perception="oracle"), TrialSinks(on_event=on_event), cancel=cancel
        )

    run = asyncio.run(go())
    assert run.result.reason == "cancelled"
    assert [e.seq for e in run.events] == list(range(len(run.events)))
    assert run.events[0].type == "trial_started" and run.events[-1].type == "trial_finished"
    assert sum(e.type == "action_started" for e in run.events) == 1
    assert not run.result.terminated


@pytest.mark.slow
def test_the_time_cap_ends_a_trial_on_the_trial_clock():
    run = asyncio.run(run_sim_trial(TrialSpec(tier=1, seed=4, perception="oracle", time_cap_s=10.0)))
    assert run.result.reason == "time_cap"
    # The cap is checked before every action and tracing segment: the clock overshoots by one primitive at most.
    assert 10.0 <= run.result.duration_s < 50.0
    ts = [e.t for e in run.events]
    assert ts == sorted(ts)
