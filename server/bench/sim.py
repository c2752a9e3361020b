"""``sgtm bench sim``: physics real-time factor, topology speed and start-state cost, measured on one core."""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from server.sim import tiers, topology
from server.sim.cable import resample_polyline
from server.sim.world import World

RTF_SIM_SECONDS = 3.0
RTF_PILES = (0, 1, 2)  # tier-0 seeds: the real-time factor varies with the pile (its number of contacts)
TOPOLOGY_REPEATS = 50
SCENE_SEEDS = (0, 1, 2)


def _rtf(world: World) -> float:
    start = time.perf_counter()
    t0 = world.time
    world.advance(RTF_SIM_SECONDS)
    return (world.time - t0) / (time.perf_counter() - start)


def run(progress: bool = True) -> dict[str, float]:
    """Measure and return {"sim_rtf", "sim_rtf_min", "topology_ms", "closure_ms", "scene_ms"}."""
    bar = tqdm(total=len(RTF_PILES) + 1 + len(SCENE_SEEDS), desc="bench sim", disable=not progress, leave=False)
    world = World()
    rtfs = []
    for seed in RTF_PILES:
        tiers.generate(0, seed, world=world)  # the default cable dropped into a pile on the table
        rtfs.append(_rtf(world))
        bar.update()

    knotted = tiers.generate(1, 0, knot="overhand", world=World()).points
    cable = resample_polyline(knotted, 200)
    topology.knot_type(cable)  # compile and warm caches
    t = time.perf_counter()
    for _ in range(TOPOLOGY_REPEATS):
        topology.knot_type(cable)
    topo_ms = (time.perf_counter() - t) / TOPOLOGY_REPEATS * 1000
    jit = topology.closure_jitters(1)[0]
    t = time.perf_counter()
    for _ in range(TOPOLOGY_REPEATS):
        topology.closure_invariants(cable, jit)
    closure_ms = (time.perf_counter() - t) / TOPOLOGY_REPEATS * 1000
    bar.update()

    times = []
    for seed in SCENE_SEEDS:
        t = time.perf_counter()
        tiers.generate(1, seed, world=world)
        times.append(time.perf_counter() - t)
        bar.update()
    bar.close()
    return {
        "sim_rtf": round(float(np.mean(rtfs)), 3),
        "sim_rtf_min": round(float(np.min(rtfs)), 3),
        "topology_ms": round(topo_ms, 3),
        "closure_ms": round(closure_ms, 3),
        "scene_ms": round(float(np.mean(times)) * 1000, 1),
    }


def describe(figures: dict[str, float]) -> list[str]:
    return [
        f"physics real-time factor (piled default cable, self-collision, one core): {figures['sim_rtf']:.2f} "
        f"(mean of {len(RTF_PILES)} piles, lowest {figures['sim_rtf_min']:.2f})",
        f"topology: {figures['topology_ms']:.2f} ms per classification of a 200-vertex cable "
        f"({figures['closure_ms']:.3f} ms per closure)",
        f"tier-1 start state (generation and settling): {figures['scene_ms']:.0f} ms",
    ]
