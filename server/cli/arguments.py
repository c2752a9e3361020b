"""Arguments more than one command takes: the scene a (tier, seed) stands for, with its overrides."""

from __future__ import annotations

import argparse

from server.core import TIERS, Knot, Position, Separation, Tightness


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """--tier, --seed and the scene overrides, with the core vocabulary as their choices."""
    p.add_argument("--tier", type=int, required=True, choices=TIERS)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--knot", choices=[str(k) for k in Knot])
    p.add_argument("--tightness", choices=[str(t) for t in Tightness])
    p.add_argument("--position", choices=[str(p) for p in Position], help="tier 1: where the knot lies")
    p.add_argument("--separation", choices=[str(s) for s in Separation], help="tier 2: cable between the knots")
