"""Scoring detections against ground truth: endpoint and knot precision/recall, stop-condition confusion."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from server.vision.percept import Keypoint, KnotDetection


@dataclass
class Counts:
    """True positives, false positives and false negatives, summed over frames."""

    tp: int = 0
    fp: int = 0
    fn: int = 0

    def add(self, tp: int, fp: int, fn: int) -> None:
        self.tp += tp
        self.fp += fp
        self.fn += fn

    @property
    def precision(self) -> float | None:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else None

    @property
    def recall(self) -> float | None:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else None

    def to_dict(self) -> dict:
        r: dict[str, float | None] = {"tp": self.tp, "fp": self.fp, "fn": self.fn}
        for k in ("precision", "recall"):
            v = getattr(self, k)
            r[k] = None if v is None else round(v, 4)
        return r


def match_endpoints(
    pred: Sequence[Keypoint], truth: Sequence[Keypoint], radius_px: float = 10.0
) -> tuple[int, int, int]:
    """Greedy one-to-one matching, nearest pairs first; a match lies within ``radius_px``."""
    if not pred or not truth:
        return 0, len(pred), len(truth)
    p = np.array([k.px for k in pred])
    t = np.array([k.px for k in truth])
    d = np.linalg.norm(p[:, None, :] - t[None, :, :], axis=-1)
    return _greedy(d, lambda x: x <= radius_px, ascending=True)


def iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Intersection over union of two (u0, v0, u1, v1) boxes."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def match_knots(
    pred: Sequence[KnotDetection], truth: Sequence[KnotDetection], min_iou: float = 0.5, with_class: bool = False
) -> tuple[int, int, int]:
    """Greedy one-to-one matching, best overlap first; a match needs IoU >= ``min_iou`` (and the class)."""
    if not pred or not truth:
        return 0, len(pred), len(truth)
    m = np.array([[iou(p.box, t.box) if (not with_class or p.cls == t.cls) else 0.0 for t in truth] for p in pred])
    return _greedy(m, lambda x: x >= min_iou, ascending=False)


def _greedy(score: np.ndarray, ok, ascending: bool) -> tuple[int, int, int]:
    order = np.argsort(score, axis=None)
    if not ascending:
        order = order[::-1]
    used_p: set[int] = set()
    used_t: set[int] = set()
    for flat in order:
        i, j = np.unravel_index(int(flat), score.shape)
        if not ok(score[i, j]):
            break
        if i in used_p or j in used_t:
            continue
        used_p.add(int(i))
        used_t.add(int(j))
    tp = len(used_p)
    return tp, score.shape[0] - tp, score.shape[1] - tp


@dataclass
class Confusion:
    """Counts of (true class, predicted class)."""

    counts: dict[str, dict[str, int]] = field(default_factory=dict)

    def add(self, truth: str, pred: str) -> None:
        row = self.counts.setdefault(truth, {})
        row[pred] = row.get(pred, 0) + 1

    def to_dict(self) -> dict:
        return {t: dict(sorted(row.items())) for t, row in self.counts.items()}
