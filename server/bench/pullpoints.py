"""Pull-point benchmark (issue 16): a dual-cage separation of an isolated loose knot from the oracle's, the
analytic and the learned pull points, in the simulator over seeded start states. The knot's box is the oracle's
in every case, so only the pull points differ; a separation succeeds when the cable's topology has no knot left."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.jobs.composition import perception_for
from server.robot.faults import RobotFault
from server.robot.sim_robot import SimCamera, SimGroundTruth, SimRobot
from server.sgtm.config import SGTMConfig
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import NoGrasp
from server.sgtm.primitives import DualCageParams, Scene, run_primitive
from server.sgtm.trial import scene_inputs
from server.sim import tiers, topology
from server.vision.backends import LearnedConfig, LearnedPerception
from server.vision.learned.config import Role
from server.vision.learned.shipped import ModelRef
from server.vision.percept import KnotDetection

SOURCES = ("oracle", "analytic", "learned")
Progress = Callable[[str], None]


@dataclass(frozen=True)
class PullCase:
    """One start state: an isolated loose knot of ``knot`` near one end (tier 1's generator), by seed."""

    seed: int
    knot: str
    tightness: str = "loose"
    position: str = "side"


def _pull_source(source: str, models: dict[str, dict] | None) -> LearnedPerception | None:
    """The backend whose ``pull_points_for`` gives ``source``'s points (None: the oracle's own)."""
    if source == "oracle":
        return None
    mode = "learned" if source == "learned" else "analytic"
    cfg = LearnedConfig(endpoints="classical", knots="classical", pull_points=mode)  # type: ignore[arg-type]
    refs = {Role(r): ModelRef.from_dict(dict(d)) for r, d in models.items()} if models is not None else None
    return LearnedPerception(learned=cfg, models=refs)


def _pair_error(pred: tuple, truth: tuple) -> list[float]:
    """Each predicted point's distance from the oracle's, in the pairing that fits best (the order is arbitrary)."""
    (a, b), (c, d) = pred, truth
    dist = lambda p, q: float(np.hypot(p[0] - q[0], p[1] - q[1]))  # noqa: E731
    straight, crossed = [dist(a, c), dist(b, d)], [dist(a, d), dist(b, c)]
    return sorted(straight if sum(straight) <= sum(crossed) else crossed)


async def _separate(case: PullCase, source: LearnedPerception | None) -> dict[str, Any]:
    state = tiers.generate(1, case.seed, knot=case.knot, tightness=case.tightness, position=case.position)
    robot = SimRobot(state.world)
    try:
        camera = SimCamera(robot)

        async def emit(ev, obs=None) -> None:
            return None

        ctx = TrialContext(
            robot, camera, perception_for("oracle"), SGTMConfig(), emit, 1e9, truth=SimGroundTruth(robot, camera)
        )
        frame, _ = await ctx.observe("perceive")
        percept, mask, _, _ = scene_inputs(ctx.perception, frame)
        if not percept.knots:
            return {"seed": case.seed, "knot": case.knot, "status": "no_knot_seen", "untied": False}
        truth = percept.knots[0]
        knot: KnotDetection = truth if source is None else source.pull_points_for(frame, [truth])[0]
        err = _pair_error(knot.pull_points, truth.pull_points)
        scene = Scene(frame, mask, tuple(e.px for e in percept.endpoints))
        try:
            out = await run_primitive(ctx, scene, DualCageParams(knot))
            status = out.status.value
        except NoGrasp as e:
            status = "refused: " + str(e)[:80]
        except RobotFault as e:  # the motion stopped on a fault, as a trial's would: scored, not fatal
            status = f"fault: {type(e).__name__}"
        untied = bool(topology.analyze(state.world.cable_points()).untangled)
        return {
            "seed": case.seed,
            "knot": case.knot,
            "status": status,
            "untied": untied,
            "pull_points": [list(map(float, p)) for p in knot.pull_points],
            "error_px": [round(e, 1) for e in sorted(err)],
        }
    finally:
        robot.close()


def run(
    seeds: int,
    first_seed: int = 0,
    knots: tuple[str, ...] = ("overhand", "figure8"),
    sources: tuple[str, ...] = SOURCES,
    models: dict[str, dict] | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Separate each seed's knot from each source's pull points; the figures per source."""
    if seeds < 1:
        raise ValueError("--seeds must be at least 1")
    unknown = [s for s in sources if s not in SOURCES]
    if unknown:
        raise ValueError(f"unknown pull-point source {unknown[0]!r}; choose from {', '.join(SOURCES)}")
    say = progress or (lambda _msg: None)
    backends = {s: _pull_source(s, models) for s in sources}
    cases = [PullCase(first_seed + k, knots[k % len(knots)]) for k in range(seeds)]
    results: dict[str, list[dict[str, Any]]] = {s: [] for s in sources}
    for case in cases:
        for s in sources:
            say(f"seed {case.seed} {case.knot}: {s} pull points")
            try:
                results[s].append(asyncio.run(_separate(case, backends[s])))
            except tiers.StartStateError as e:
                results[s].append({"seed": case.seed, "knot": case.knot, "status": f"no start state: {e}"})
    summary = {}
    for s, rows in results.items():
        scored = [r for r in rows if "untied" in r and r["status"] != "no_knot_seen"]
        errs = [e for r in scored for e in r.get("error_px", [])]
        summary[s] = {
            "untied": sum(r["untied"] for r in scored),
            "n": len(scored),
            "force_stops": sum(r["status"] == "force_stop" for r in scored),
            "refused": sum(r["status"].startswith("refused") for r in scored),
            "faults": sum(r["status"].startswith("fault") for r in scored),
            "median_error_px": round(float(np.median(errs)), 1) if errs else None,
        }
    return {"seeds": seeds, "first_seed": first_seed, "knots": list(knots), "summary": summary, "trials": results}


def describe(fig: dict[str, Any]) -> list[str]:
    """The figures as text, one line per source."""
    lines = [f"dual-cage separation of a loose isolated knot, {fig['seeds']} seeds from {fig['first_seed']}:"]
    for s, v in fig["summary"].items():
        err = "" if s == "oracle" else f", pull points {v['median_error_px']} px from the oracle's (median)"
        lines.append(
            f"  {s:9s} untied {v['untied']}/{v['n']}  force stops {v['force_stops']}  refused {v['refused']}"
            f"  faults {v['faults']}{err}"
        )
    return lines
