"""Which frames a simulated label set holds: start states cycling through the tiers asked for, every third
frame a physical-tracing view cycling through the view kinds, the same for the same seed."""

from __future__ import annotations

from server.sim.label_frames import LabelFrameConfig, plan
from server.sim.tracing_views import VIEW_KINDS


def test_the_plan_mixes_start_states_and_tracing_views() -> None:
    items = plan(12, [0, 2], seed=7)
    assert [i.index for i in items] == list(range(12)) and [i.seed for i in items] == list(range(7, 19))
    views = [i.view for i in items if i.view is not None]
    assert [i.index for i in items if i.view is not None] == [2, 5, 8, 11] and views == list(VIEW_KINDS)
    assert [i.tier for i in items if i.view is None] == [0, 2] * 4
    assert plan(12, [0, 2], seed=7) == items
    assert all(i.view is None for i in plan(5, [1], 0, LabelFrameConfig(tracing_view_every=0)))
