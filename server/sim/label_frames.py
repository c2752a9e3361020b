"""Simulated camera frames with ground-truth labels, for label sets: settled start states of the paper's tiers,
mixed with physical-tracing views (the cable held up between the grippers), as the paper's endpoint set mixed
images of the cable on the table and in the grippers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from server.sim import labels, tiers, topology, tracing_views
from server.sim.render import Renderer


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


def render(item: FramePlan, renderer: Renderer, cfg: LabelFrameConfig | None = None) -> tuple[np.ndarray, dict]:
    """The frame's gray image and its ``labels.json`` ground truth."""
    cfg = cfg or LabelFrameConfig()
    if item.view is not None:
        world = tracing_views.build(item.view, item.seed).world
    else:
        assert item.tier is not None
        err: Exception | None = None
        for k in range(cfg.seed_retries):
            try:
                world = tiers.generate(item.tier, item.seed + 100_003 * k).world
                break
            except tiers.StartStateError as e:
                err = e
        else:
            raise RuntimeError(f"frame {item.index}: no tier-{item.tier} start state near seed {item.seed}: {err}")
    points = world.cable_points()
    capture = renderer.render_world(world)
    truth = labels.scene_labels(points, topology.analyze(points), capture, world.cfg.cable)
    return capture.gray, truth
