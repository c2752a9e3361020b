"""Perception benchmark: simulated scenes across the tiers, scored against ground truth, plus the stop condition
on simulated tracing views and the time per step."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from server.core import CameraModel
from server.jobs.composition import perception_for
from server.sim import labels as sim_labels
from server.sim import start_cache, tiers, topology, tracing_views
from server.sim.render import Capture, Renderer
from server.vision.backends import PerceptionBackend
from server.vision.capture_folder import truth_from_labels
from server.vision.frame import Frame
from server.vision.percept import Keypoint, Percept
from server.vision.scoring import Confusion, Counts, match_endpoints, match_knots

Progress = Callable[[str], None]
ENDPOINT_MATCH_PX = 8.0  # issue 16's endpoint figures; the older 10 px figure stays beside it


def to_frame(capture: Capture, truth: dict | None = None) -> Frame:
    """A simulator capture as perception's frame (ground truth attached for the oracle and for scoring)."""
    return Frame(capture.depth, capture.gray, capture.points, CameraModel.from_dict(capture.camera.to_dict()), truth)


@dataclass
class SceneScores:
    endpoints: Counts
    knots: Counts
    knots_with_class: Counts

    @classmethod
    def empty(cls) -> SceneScores:
        return cls(Counts(), Counts(), Counts())

    def add(self, pred: Percept, gt: Percept) -> None:
        self.endpoints.add(*match_endpoints(pred.endpoints, gt.endpoints))
        self.knots.add(*match_knots(pred.knots, gt.knots))
        self.knots_with_class.add(*match_knots(pred.knots, gt.knots, with_class=True))


def _median(xs: list[float]) -> float | None:
    return round(float(np.median(xs)), 3) if xs else None


def run(
    n: int,
    seed: int,
    backend: str = "classical",
    views_per_kind: int = 2,
    progress: Progress | None = None,
    models: dict[str, dict] | None = None,
) -> dict:
    """Score ``backend`` on ``n`` scenes (tiers 0, 1, 2 in turn) and on tracing views (endpoints, and the stop
    condition); returns the figures. ``models``: the learned backend's files by role (else the shipped ones)."""
    if n < 1:
        raise ValueError("--n must be at least 1")
    say = progress or (lambda _msg: None)
    renderer = Renderer()
    perception: PerceptionBackend = perception_for(backend, models)
    per_tier = {t: SceneScores.empty() for t in (0, 1, 2)}
    overall = SceneScores.empty()
    endpoints_8px = Counts()
    render_ms: list[float] = []
    skipped: list[int] = []
    perceive_ms: list[float] = []
    for k in range(n):
        tier, s = k % 3, seed + k
        say(f"scene {k + 1}/{n}: tier {tier} seed {s}")
        try:
            state = start_cache.generate(tier, s, cache=start_cache.StartStateCache.from_env())
        except tiers.StartStateError:
            skipped.append(s)  # no settled start state for this seed: reported, not scored
            continue
        capture = renderer.render_world(state.world)
        render_ms.append(capture.timing_ms["total"])
        labels = sim_labels.scene_labels(state.points, state.topology, capture, state.world.cfg.cable)
        frame = to_frame(capture, labels)
        t0 = time.perf_counter()
        pred = perception.perceive(frame)
        perceive_ms.append((time.perf_counter() - t0) * 1e3)
        gt = truth_from_labels(labels)
        per_tier[tier].add(pred, gt)
        overall.add(pred, gt)
        endpoints_8px.add(*match_endpoints(pred.endpoints, gt.endpoints, ENDPOINT_MATCH_PX))
    # Steady-state frame time: the last scene again and again (the first frame of each new scene pays for cold
    # caches after the physics).
    steady: list[float] = []
    if render_ms:
        for _ in range(20):
            steady.append(renderer.render_world(state.world).timing_ms["total"])
    confusion = Confusion()
    stop_ms: list[float] = []
    view_endpoints = Counts()
    for kind in tracing_views.VIEW_KINDS:
        for j in range(views_per_kind):
            say(f"tracing view {kind} {j + 1}/{views_per_kind}")
            view = tracing_views.build(kind, seed + j)
            capture = renderer.render_world(view.world)
            points = view.world.cable_points()
            view_labels = sim_labels.scene_labels(points, topology.analyze(points), capture, view.world.cfg.cable)
            frame = to_frame(capture)
            eps: list[Keypoint] | None = None
            if backend == "oracle":
                eps = _true_endpoints(view)
            else:
                truth_eps = truth_from_labels(view_labels).endpoints
                view_endpoints.add(*match_endpoints(perception.endpoints(frame), truth_eps, ENDPOINT_MATCH_PX))
            t0 = time.perf_counter()
            result = perception.stop_condition(frame, view.gripper, view.front, view.remaining_m, eps)
            stop_ms.append((time.perf_counter() - t0) * 1e3)
            confusion.add(kind, result.decision.value)
    return {
        "backend": backend,
        "n_scenes": n,
        "seed": seed,
        "skipped_seeds": skipped,
        "endpoints": overall.endpoints.to_dict(),
        "endpoints_8px": endpoints_8px.to_dict(),
        "tracing_view_endpoints_8px": view_endpoints.to_dict(),
        "knots": overall.knots.to_dict(),
        "knots_with_class": overall.knots_with_class.to_dict(),
        "per_tier": {
            str(t): {
                "endpoints": sc.endpoints.to_dict(),
                "knots": sc.knots.to_dict(),
                "knots_with_class": sc.knots_with_class.to_dict(),
            }
            for t, sc in per_tier.items()
        },
        "stop_condition": {"views_per_kind": views_per_kind, "confusion": confusion.to_dict()},
        "ms": {
            "render_median": _median(render_ms),
            "render_steady_median": _median(steady),
            "perceive_median": _median(perceive_ms),
            "perceive_max": round(max(perceive_ms), 3) if perceive_ms else None,
            "stop_condition_median": _median(stop_ms),
        },
    }


def _true_endpoints(view: tracing_views.TracingView) -> list[Keypoint]:
    """Oracle endpoints for a tracing view: the cable's two ends, in 3-D."""
    p = view.world.cable_points()
    return [Keypoint((0.0, 0.0), 1.0, (float(p[i, 0]), float(p[i, 1]), float(p[i, 2]))) for i in (0, -1)]


def describe(fig: dict) -> list[str]:
    def pr(c: dict) -> str:
        f = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
        return f"precision {f(c['precision'])}  recall {f(c['recall'])}  (tp {c['tp']}, fp {c['fp']}, fn {c['fn']})"

    lines = [
        f"perception benchmark: backend {fig['backend']}, {fig['n_scenes']} scenes from seed {fig['seed']}",
        f"  endpoints (10 px):            {pr(fig['endpoints'])}",
        f"  endpoints (8 px):             {pr(fig['endpoints_8px'])}",
        f"  tracing-view endpoints (8 px): {pr(fig['tracing_view_endpoints_8px'])}",
        f"  knots (IoU >= 0.5):           {pr(fig['knots'])}",
        f"  knots with class:             {pr(fig['knots_with_class'])}",
    ]
    for t, sc in fig["per_tier"].items():
        lines.append(f"  tier {t}: endpoints recall {sc['endpoints']['recall']}, knots recall {sc['knots']['recall']}")
    lines.append(f"  stop condition ({fig['stop_condition']['views_per_kind']} views per kind), truth -> decisions:")
    for t, row in fig["stop_condition"]["confusion"].items():
        lines.append(f"    {t:9s} {row}")
    ms = fig["ms"]
    lines.append(
        f"  ms: render {ms['render_median']} (median over scenes; {ms['render_steady_median']} "
        f"re-rendering one scene), perceive {ms['perceive_median']} (median, max "
        f"{ms['perceive_max']}), stop condition {ms['stop_condition_median']}"
    )
    return lines
