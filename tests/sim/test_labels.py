"""Ground-truth labels agree with the topology and with what the frame shows."""

import numpy as np
import pytest

from server.sim import curves, labels, tiers
from server.sim.render import Renderer
from server.sim.topology import analyze
from tests.sim import manipulation as m


@pytest.fixture(scope="module")
def renderer():
    return Renderer()


@pytest.mark.parametrize(("seed", "knot"), [(3, "figure8"), (5, "overhand")])
def test_tier1_labels_follow_the_knot_interval(renderer, seed, knot):
    state = tiers.generate(1, seed, knot=knot)
    cap = renderer.render_world(state.world)
    lab = labels.scene_labels(state.points, state.topology, cap, state.world.cfg.cable)
    assert len(lab["knots"]) == state.topology.n_knots == 1
    k = lab["knots"][0]
    assert k["class"] == knot and k["knot_type"] == state.topology.intervals[0][2]
    u0, v0, u1, v1 = k["box"]
    # Box covers the projection of the interval's vertices; pull points lie inside it and inside the interval.
    a, b, _ = state.topology.intervals[0]
    length = state.world.cfg.cable.length_m
    for (u, v), s in zip(k["pull_points"], k["pull_points_s_m"], strict=True):
        assert u0 <= u <= u1 and v0 <= v <= v1
        assert a * length - 0.02 <= s <= b * length + 0.02
    assert abs(k["pull_points_s_m"][0] - k["pull_points_s_m"][1]) >= 0.05
    # Both ends of a settled start state are on the table and in view.
    assert [e["visible"] for e in lab["endpoints"]] == [True, True]
    uv, _ = cap.camera.project(state.points[[0, -1]])
    assert np.array([e["px"] for e in lab["endpoints"]]) == pytest.approx(uv, abs=0.01)
    # An overhand knot has at least 3 crossings in any diagram, a figure-eight at least 4.
    inside = [c for c in lab["crossings"] if u0 <= c["px"][0] <= u1 and v0 <= c["px"][1] <= v1]
    assert len(inside) >= (3 if knot == "overhand" else 4)


def test_crossing_labels_say_which_strand_is_on_top(renderer):
    loop = curves.curl(0.1, 0.0025) + np.array([0.3, -0.1, 0.0])
    cap = renderer.render_cable(loop)
    lab = labels.scene_labels(loop, analyze(loop), cap, renderer.cable)
    assert lab["knots"] == []
    (c,) = lab["crossings"]
    assert c["over_s_m"] > c["under_s_m"]  # the curl's second pass is the higher one
    assert c["over_visible"]
    u, v = (round(x) for x in c["px"])
    assert cap.arclength[v, u] == pytest.approx(c["over_s_m"], abs=0.02)


def test_endpoint_hidden_under_a_gripper_is_not_visible(renderer):
    state, _ = m.gripper_over_last_end()
    world = state.world
    cap = renderer.render_world(world)
    lab = labels.scene_labels(world.cable_points(), state.topology, cap, world.cfg.cable)
    assert lab["endpoints"][0]["visible"] is True
    assert lab["endpoints"][1]["visible"] is False
