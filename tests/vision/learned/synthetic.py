"""Synthetic labelled frames for the learned-perception tests: bright cable strokes on a dark table, their ends as
endpoints and a drawn loop as a knot with pull points, so a tiny network can learn them in a few steps."""

from __future__ import annotations

import cv2
import numpy as np

from server.vision.annotation import validate_annotation
from server.vision.learned.data import Sample

W, H = 160, 120


def sample(i: int, w: int = W, h: int = H) -> Sample:
    """Frame ``i``: one stroke with two ends; odd frames also hold a knot (a small loop) with pull points."""
    rng = np.random.default_rng(i)
    img = np.full((h, w), 40, np.uint8)
    a = rng.uniform([15, 15], [w * 0.4, h - 15])
    b = rng.uniform([w * 0.6, 15], [w - 15, h - 15])
    cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), 220, 3)
    knots = []
    if i % 2:
        c = rng.uniform([35, 35], [w - 35, h - 35])
        r = 10
        cv2.circle(img, (int(c[0]), int(c[1])), r, 220, 3)
        box = [c[0] - r - 4, c[1] - r - 4, c[0] + r + 4, c[1] + r + 4]
        pulls = [[c[0] - r, c[1]], [c[0] + r, c[1]]]
        knots.append({"box": box, "class": "overhand", "pull_points": pulls})
    doc = {"endpoints": [{"x": a[0], "y": a[1]}, {"x": b[0], "y": b[1]}], "knots": knots}
    return Sample(i, img, validate_annotation(doc, w, h))


def samples(n: int) -> list[Sample]:
    return [sample(i) for i in range(n)]
