"""Simulated camera frames with ground-truth labels, for label sets: settled start states of the paper's tiers,
mixed with physical-tracing views (the cable held up between the grippers), as the paper's endpoint set mixed
images of the cable on the table and in the grippers."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from server.sim import labels, tiers, topology, tracing_views
from server.sim.render import Renderer, SensorConfig


@dataclass(frozen=True)
class LabelFrameConfig:
    tracing_view_every: int = 3  # ours: every third frame is a physical-tracing view, the rest start states
    seed_retries: int = 3  # a start state that cannot be built is tried with the next seeds


@dataclass(frozen=True)
class FramePlan:
    """What frame ``index`` of a set shows: a tier's start state, or a tracing view of ``view`` kind."""

    index: int
    seed: int
    tier: int | None = None
    view: str | None = None

    def describe(self) -> dict[str, Any]:
        return {"index": self.index, "seed": self.seed, "tier": self.tier, "view": self.view}


def plan(n: int, tier_choice: list[int], seed: int, cfg: LabelFrameConfig | None = None) -> list[FramePlan]:
    """The ``n`` frames of a set, deterministic in ``seed``: start states cycle through the tiers asked for,
    tracing views through the view kinds."""
    cfg = cfg or LabelFrameConfig()
    out: list[FramePlan] = []
    scenes = views = 0
    for i in range(n):
        if cfg.tracing_view_every and i % cfg.tracing_view_every == cfg.tracing_view_every - 1:
            kind = tracing_views.VIEW_KINDS[views % len(tracing_views.VIEW_KINDS)]
            out.append(FramePlan(i, seed + i, view=kind))
            views += 1
        else:
            out.append(FramePlan(i, seed + i, tier=tier_choice[scenes % len(tier_choice)]))
            scenes += 1
    return out


def _world(item: FramePlan, cfg: LabelFrameConfig):
    if item.view is not None:
        return tracing_views.build(item.view, item.seed).world
    assert item.tier is not None
    err: Exception | None = None
    for k in range(cfg.seed_retries):
        try:
            return tiers.generate(item.tier, item.seed + 100_003 * k).world
        except tiers.StartStateError as e:
            err = e
    raise RuntimeError(f"frame {item.index}: no tier-{item.tier} start state near seed {item.seed}: {err}")


def render(item: FramePlan, renderer: Renderer, cfg: LabelFrameConfig | None = None) -> tuple[np.ndarray, dict]:
    """The frame's gray image and its ``labels.json`` ground truth."""
    return render_views(item, [renderer], cfg)[0]


def render_views(
    item: FramePlan, renderers: list[Renderer], cfg: LabelFrameConfig | None = None
) -> list[tuple[np.ndarray, dict]]:
    """The frame's scene built once (the physics) and seen by each renderer: gray images with their ground truth."""
    cfg = cfg or LabelFrameConfig()
    world = _world(item, cfg)
    points = world.cable_points()
    topo = topology.analyze(points)
    out = []
    for renderer in renderers:
        capture = renderer.render_world(world)
        out.append((capture.gray, labels.scene_labels(points, topo, capture, world.cfg.cable)))
    return out


@dataclass(frozen=True)
class DomainRandomisation:
    """Ranges the sensor model's look is drawn from, per rendering (ours): the room's light and the projector's,
    the cable's and the table's brightness, and the sensor's noise, so a network trained on simulated frames has
    seen more than one camera and one table. The ranges keep the paper's light cable on a dark table: the cable
    reads at least ~130 and the table at most ~40 gray levels, either side of segmentation's threshold."""

    cable_albedo: tuple[float, float] = (0.65, 0.95)
    connector_albedo: tuple[float, float] = (0.55, 0.9)
    table_albedo: tuple[float, float] = (0.02, 0.12)
    ambient: tuple[float, float] = (0.5, 0.75)
    diffuse: tuple[float, float] = (0.3, 0.5)
    intensity_noise: tuple[float, float] = (1.5, 6.0)
    depth_noise_m: tuple[float, float] = (0.0003, 0.001)

    def sensor(self, rng: np.random.Generator, base: SensorConfig | None = None) -> SensorConfig:
        """One draw: the base sensor with each randomised field uniform in its range."""
        draws: dict[str, Any] = {f.name: float(rng.uniform(*getattr(self, f.name))) for f in fields(self)}
        return replace(base or SensorConfig(), **draws, seed=int(rng.integers(2**31)))
