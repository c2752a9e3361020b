"""The paper's start states (§V-A): every tier variant yields the requested knots, settled, inside the workspace."""

import itertools

import numpy as np
import pytest

from server.core import Knot, Position, Separation, Tightness, sample_spec
from server.sim import curves, tiers
from server.sim.world import WorldConfig

SEEDS = (0, 1)


def variants(*choices) -> list[tuple]:
    """Every combination of the choices once, the seeds in a checkerboard over them: each choice meets each seed."""
    combos = itertools.product(*(list(enumerate(c)) for c in choices))
    return [(*(v for _, v in combo), SEEDS[sum(i for i, _ in combo) % len(SEEDS)]) for combo in combos]


def check(state: tiers.StartState, expected: list[str]) -> None:
    p = state.points
    t = WorldConfig().table
    assert sorted(k for _, _, k in state.topology.intervals) == sorted(expected)
    assert state.topology.n_knots == len(expected)
    assert (p[:, 0] >= t.workspace_x_m[0]).all() and (p[:, 0] <= t.workspace_x_m[1]).all()
    assert (p[:, 1] >= t.workspace_y_m[0]).all() and (p[:, 1] <= t.workspace_y_m[1]).all()
    assert (p[:, 2] > -0.001).all() and (p[:, 2] < 0.1).all()  # on the table
    assert float(np.abs(state.world.cable.velocities(state.world.data)).max()) < 0.02  # settled


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_tier0_is_an_unknotted_pile_dropped_from_1_5_m_without_nan_or_interpenetration(seed):
    state = tiers.generate(0, seed)
    check(state, [])
    assert state.topology.untangled
    p = state.points
    assert np.isfinite(p).all()
    # Strands may press into each other by at most a fifth of a diameter.
    assert curves.min_segment_distance(p, 1) > 0.8 * 2 * state.world.cfg.cable.radius_m
    assert abs(state.world.cable.arclength(p) / 2.7 - 1) < 0.01


@pytest.mark.slow
@pytest.mark.parametrize(
    ("knot", "tightness", "position", "seed"),
    variants(Knot, Tightness, Position),
)
def test_tier1_has_the_requested_knot(knot, tightness, position, seed):
    state = tiers.generate(1, seed, knot=knot, tightness=tightness, position=position)
    check(state, [knot.knot_type])
    assert state.spec.position == position
    # The knot sits where the position asks, measured from the endpoint the spec names.
    a, b, _ = state.topology.intervals[0]
    centre_m = (a + b) / 2 * 2.7
    from_end = centre_m if state.spec.from_end == 0 else 2.7 - centre_m
    lo, hi = {"side": (0.0, 0.55), "mid": (0.45, 1.05), "center": (1.15, 1.8)}[position]
    assert lo <= from_end <= hi


@pytest.mark.slow
@pytest.mark.parametrize(
    ("knot", "tightness", "separation", "seed"),
    variants(Knot, Tightness, Separation),
)
def test_tier2_has_two_knots_at_the_requested_separation(knot, tightness, separation, seed):
    state = tiers.generate(2, seed, knot=knot, tightness=tightness, separation=separation)
    check(state, [knot.knot_type] * 2)
    (a1, b1, _), (a2, b2, _) = state.topology.intervals
    centres = abs((a2 + b2) - (a1 + b1)) / 2 * 2.7
    gap = (a2 - b1) * 2.7
    if separation == "near":
        assert gap < 0.75
    else:
        assert centres > 1.4  # knot cores sit 1.5 m apart; the minimal intervals are a little inside them


def test_mixed_knot_types_are_sampled_in_tier2():
    kinds = {tuple(k.kind for k in sample_spec(2, s).knots) for s in range(40)}
    assert ("overhand", "figure8") in kinds or ("figure8", "overhand") in kinds


def test_bad_overrides_are_rejected_with_the_choices():
    with pytest.raises(ValueError, match="overhand, figure8"):
        sample_spec(1, 0, knot="bowline")
    with pytest.raises(ValueError, match="tier must be"):
        sample_spec(3, 0)
