"""The five primitives on the simulated robot: real MuJoCo physics, the real renderer, oracle detections."""

import numpy as np
import pytest

from server.sgtm import primitives as prim
from server.sgtm.config import PhysicalTracingConfig, SGTMConfig
from server.sgtm.primitives import tracing
from server.sim import tiers, topology
from server.sim.cable import CableConfig
from server.sim.world import World, WorldConfig
from tests.sgtm.scenes import Bench, straightened

# Tracing an untangled cable scores no knots: a coarser cable (27 mm edges, as 101 vertices on 2.7 m) runs it at
# a third of the cost, and 1.6 m of it (two straight runs and a turn) at about half the segments again; the
# protocol's trials trace the whole 2.7 m.
_TRACED_M = 1.6
COARSE = WorldConfig(
    cable=CableConfig(
        length_m=_TRACED_M, n_vertices=61, mass_kg=CableConfig().mass_kg * _TRACED_M / CableConfig().length_m
    )
)


def _near_end(percept, world, end: int):
    """The detected endpoint nearest cable end 0 (USB-A) or 1 (micro-USB)."""
    tip = world.cable_points()[0 if end == 0 else -1]
    return min(
        range(len(percept.endpoints)),
        key=lambda i: np.linalg.norm(np.asarray(percept.endpoints[i].point or (9, 9, 9))[:2] - tip[:2]),
    )


@pytest.mark.slow
def test_reidemeister_pulls_the_endpoints_1_2_m_apart_and_keeps_the_knot():
    state = tiers.generate(1, 3, knot="overhand", tightness="loose", position="center")
    b = Bench(state.world)
    try:
        scene, percept, traces = b.scene()
        assert len(percept.endpoints) == 2
        out = b.run(
            scene, prim.ReidemeisterParams((percept.endpoints[0].px, percept.endpoints[1].px), (traces[0], traces[1]))
        )
        assert out.status is prim.Outcome.OK, out.detail
        # The jaws hold the cable 3 cm in from each plug: the ends themselves are a little further apart.
        assert out.detail["pulled_apart_m"] == pytest.approx(1.18, abs=0.03)
        after = topology.analyze(b.world.cable_points())
        assert after.knot_type == "3_1" and after.n_knots == 1
    finally:
        b.close()


@pytest.mark.slow
def test_tracing_a_straightened_cable_reaches_the_far_endpoint_and_verifies_it(monkeypatch):
    world = World(COARSE)
    world.set_cable(straightened(world))
    world.settle(1.0)
    # the robot knows the cable's length (paper), here the shorter one
    cfg = SGTMConfig(tracing=PhysicalTracingConfig(cable_length_m=_TRACED_M))
    b = Bench(world, cfg)
    at_release = []
    release = prim.release_all

    async def spy(ctx):
        for arm in prim.Arm:
            if world.grips[arm] is prim.Grip.PINCH:
                at_release.append(world.pinched_vertex(arm))
        await release(ctx)

    monkeypatch.setattr(tracing, "release_all", spy)
    try:
        scene, percept, traces = b.scene()
        i = _near_end(percept, world, 0)  # the end at the start of the first leg, in reach
        params = prim.TraceParams(percept.endpoints[i].px, traces[i], from_endpoint=True)
        out = b.run(scene, params)
        assert out.status is prim.Outcome.ENDPOINT_REACHED, out.detail
        # Verified for real: the sliding jaws stopped within 0.3 m of the far end of the cable.
        n = world.cable.n
        assert max(at_release) >= n - 1 - round(0.3 / world.cfg.cable.spacing_m)
        print(f"\n[trace] {out.detail['segments']} segments, {out.detail['regrasps']} table re-grasps")
        assert out.detail["segments"] >= 10 and out.detail["regrasps"] >= 1
    finally:
        b.close()


@pytest.mark.slow
def test_tracing_into_a_knot_stops_with_knot_within_a_segment_of_it(monkeypatch):
    state = tiers.generate(1, 6, knot="figure8", tightness="dense", position="mid")
    world = state.world
    b = Bench(world)
    try:
        scene, percept, traces = b.scene()
        a, bnd, _ = state.topology.intervals[0]
        end = 0 if a * world.cfg.cable.length_m < (1 - bnd) * world.cfg.cable.length_m else 1
        i = _near_end(percept, world, end)
        params = prim.TraceParams(percept.endpoints[i].px, traces[i], from_endpoint=True)
        out = b.run(scene, params)
        assert out.status is prim.Outcome.KNOT_FOUND, out.detail
        slider = prim.Arm(out.detail["slider"])
        v = world.nearest_vertex(world.gripper_pose(slider)[:3])[0]
        s = v / (world.cable.n - 1)
        topo = topology.analyze(world.cable_points())
        knot_start = topo.intervals[0][0] if end == 0 else topo.intervals[-1][1]
        assert abs(s - knot_start) * world.cfg.cable.length_m <= 0.1 + 0.05
    finally:
        b.close()


@pytest.mark.slow
def test_dual_cage_separation_unties_an_isolated_loose_overhand():
    """A loose overhand near an end, oracle pull points. Measured: seeds 0-3 all untie (7 of 8 over seeds 0-7;
    seed 7 stopped at the 3 N force limit with the knot still in). The suite runs seed 1 here; seed 0, the same
    separation from the oracle's points, is run by ``tests/bench/test_pullpoints.py``, and
    ``sgtm bench pullpoints --seeds 8`` measures more."""
    state = tiers.generate(1, 1, knot="overhand", tightness="loose", position="side")
    b = Bench(state.world)
    try:
        scene, percept, _ = b.scene()
        assert percept.knots
        b.run(scene, prim.DualCageParams(percept.knots[0]))
        assert topology.analyze(state.world.cable_points()).untangled
    finally:
        b.close()
