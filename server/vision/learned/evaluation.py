"""Validation metrics of a role's networks on held-out images: endpoint precision and recall at 8 px, knot AP50 with
precision, recall and class accuracy at the operating threshold, and pull points right within 10 px."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from torch import nn

from server.vision.learned import predict
from server.vision.learned.config import KNOT_CLASSES, DecodeConfig, NetConfig, Role
from server.vision.learned.data import Sample, knot_class_index
from server.vision.percept import Keypoint, KnotDetection
from server.vision.scoring import Counts, iou, match_endpoints, match_knots

NO_PULLS = ((0.0, 0.0), (0.0, 0.0))


def _r(v: float | None) -> float | None:
    return None if v is None else round(float(v), 4)


EndpointPredictions = list[tuple[list[Keypoint], list[Keypoint]]]  # per image: (scored predictions, truth)
KnotPredictions = list[tuple[list[Any], list[tuple[tuple[float, float, float, float], int]]]]
#: ours: the operating thresholds tried on the validation images when a run ends (its best F1 is kept)
THRESHOLD_GRID: tuple[float, ...] = tuple(round(0.1 + 0.05 * i, 2) for i in range(17))


def endpoint_predictions(
    models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig, threshold: float
) -> EndpointPredictions:
    low = replace(dec, endpoint_threshold=threshold)
    out = []
    for s in val:
        pred = [Keypoint(p.px, p.score) for p in predict.endpoints(models[0], cfg, s.gray, low)]
        truth = [Keypoint((e.x, e.y), 1.0) for e in s.annotation.endpoints if e.visible]
        out.append((pred, truth))
    return out


def endpoint_scores(preds: EndpointPredictions, threshold: float, dec: DecodeConfig) -> dict[str, Any]:
    c = Counts()
    for pred, truth in preds:
        c.add(*match_endpoints([p for p in pred if p.score >= threshold], truth, dec.endpoint_match_px))
    return {
        "precision": _r(c.precision),
        "recall": _r(c.recall),
        "f1": _r(_f1(c)),
        "threshold": threshold,
        **c.to_dict(),
    }


def endpoint_metrics(
    models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig
) -> dict[str, Any]:
    preds = endpoint_predictions(models, cfg, val, dec, dec.endpoint_threshold)
    return endpoint_scores(preds, dec.endpoint_threshold, dec)


def _f1(c: Counts) -> float:
    return 2 * c.tp / (2 * c.tp + c.fp + c.fn) if c.tp + c.fp + c.fn else 0.0


def average_precision(scored_hits: list[tuple[float, bool]], n_truth: int) -> float | None:
    """All-point interpolated AP of detections ``(score, true positive)`` against ``n_truth`` objects."""
    if n_truth == 0:
        return None
    if not scored_hits:
        return 0.0
    hits = np.array([h for _, h in sorted(scored_hits, key=lambda t: -t[0])], dtype=float)
    tp = np.cumsum(hits)
    recall = tp / n_truth
    precision = tp / np.arange(1, len(hits) + 1)
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[0.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    return float(np.sum((r[1:] - r[:-1]) * p[1:]))


def knot_predictions(
    models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig
) -> KnotPredictions:
    """Each image's detections at any score (down to 0.01), with its labelled boxes and class indices."""
    low = replace(dec, knot_threshold=0.01, max_detections=32)
    return [
        (
            predict.knots(models[0], cfg, s.gray, low),
            [(k.box, knot_class_index(k.cls.value)) for k in s.annotation.knots],
        )
        for s in val
    ]


def knot_scores(preds: KnotPredictions, threshold: float) -> dict[str, Any]:
    """AP50 per class (averaged over the classes present) from detections at any score; precision, recall and
    class accuracy of matched boxes at ``threshold``."""
    per_class: dict[int, list[tuple[float, bool]]] = {i: [] for i in range(len(KNOT_CLASSES))}
    n_truth = dict.fromkeys(per_class, 0)
    c = Counts()
    right_class = matched = 0
    for dets, truth in preds:
        for _, cl in truth:
            n_truth[cl] += 1
        for cl in per_class:
            used: set[int] = set()
            for d in sorted((d for d in dets if KNOT_CLASSES.index(d.cls) == cl), key=lambda d: -d.score):
                best, best_j = 0.5, None
                for j, (box, tc) in enumerate(truth):
                    if tc == cl and j not in used and iou(d.box, box) >= best:
                        best, best_j = iou(d.box, box), j
                if best_j is not None:
                    used.add(best_j)
                per_class[cl].append((d.score, best_j is not None))
        op = [KnotDetection(d.box, d.cls, d.score, NO_PULLS) for d in dets if d.score >= threshold]
        gt = [KnotDetection(b, KNOT_CLASSES[tc], 1.0, NO_PULLS) for b, tc in truth]
        c.add(*match_knots(op, gt))
        for o in op:
            best_iou, best_cls = 0.0, None
            for g in gt:
                v = iou(o.box, g.box)
                if v >= 0.5 and v > best_iou:
                    best_iou, best_cls = v, g.cls
            if best_cls is not None:
                matched += 1
                right_class += int(best_cls == o.cls)
    aps = [ap for cl in per_class if (ap := average_precision(per_class[cl], n_truth[cl])) is not None]
    return {
        "ap50": _r(float(np.mean(aps))) if aps else None,
        "precision": _r(c.precision),
        "recall": _r(c.recall),
        "f1": _r(_f1(c)),
        "class_accuracy": _r(right_class / matched) if matched else None,
        "threshold": threshold,
        **c.to_dict(),
    }


def knot_metrics(
    models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig
) -> dict[str, Any]:
    return knot_scores(knot_predictions(models, cfg, val, dec), dec.knot_threshold)


def pull_metrics(
    models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig
) -> dict[str, Any]:
    """A knot's prediction is right when both points lie within ``pull_match_px`` of the two labelled ones, in
    either order (given the labelled box, so the figure is the cascade's alone)."""
    right = total = 0
    for s in val:
        knots = [k for k in s.annotation.knots if k.pull_points is not None]
        preds = predict.pull_points(list(models), cfg, s.gray, [k.box for k in knots])
        for k, ((a, b), _) in zip(knots, preds, strict=True):
            assert k.pull_points is not None
            t = np.array(k.pull_points)
            p = np.array([a, b])
            d_same = max(np.linalg.norm(p[0] - t[0]), np.linalg.norm(p[1] - t[1]))
            d_swap = max(np.linalg.norm(p[0] - t[1]), np.linalg.norm(p[1] - t[0]))
            right += int(min(d_same, d_swap) <= dec.pull_match_px)
            total += 1
    return {"success": _r(right / total) if total else None, "right": right, "knots": total}


def evaluate(models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig) -> dict[str, Any]:
    for m in models:
        m.eval()
    if cfg.role is Role.ENDPOINTS:
        return endpoint_metrics(models, cfg, val, dec)
    if cfg.role is Role.KNOTS:
        return knot_metrics(models, cfg, val, dec)
    return pull_metrics(models, cfg, val, dec)


def operating_point(
    models: Sequence[nn.Module], cfg: NetConfig, val: Sequence[Sample], dec: DecodeConfig
) -> tuple[float, dict[str, Any]] | None:
    """The detection threshold of ``THRESHOLD_GRID`` with the best F1 on the validation images (a tie goes to the
    lower, more recall), and the metrics there; None for the pull points, which have no threshold."""
    for m in models:
        m.eval()
    scores: list[dict[str, Any]]
    if cfg.role is Role.ENDPOINTS:
        preds = endpoint_predictions(models, cfg, val, dec, THRESHOLD_GRID[0])
        scores = [endpoint_scores(preds, th, dec) for th in THRESHOLD_GRID]
    elif cfg.role is Role.KNOTS:
        kpreds = knot_predictions(models, cfg, val, dec)
        scores = [knot_scores(kpreds, th) for th in THRESHOLD_GRID]
    else:
        return None
    best = max(scores, key=lambda m: (m["f1"] or 0.0, -m["threshold"]))
    return float(best["threshold"]), best


def headline(role: Role, metrics: dict[str, Any]) -> float:
    """The one number that picks the best epoch: endpoint F1, knot AP50, pull-point success."""
    key = {Role.ENDPOINTS: "f1", Role.KNOTS: "ap50", Role.PULLPOINTS: "success"}[role]
    v = metrics.get(key)
    return float(v) if v is not None else 0.0
