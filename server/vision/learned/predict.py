"""Inference: a role's networks on a gray frame, decoded to frame pixels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torchvision.models.detection.transform import GeneralizedRCNNTransform

from server.vision.learned import data, heatmaps
from server.vision.learned.config import KNOT_CLASSES, Arch, DecodeConfig, NetConfig
from server.vision.learned.heatmaps import View


@dataclass(frozen=True)
class PointDetection:
    px: tuple[float, float]
    score: float


@dataclass(frozen=True)
class BoxDetection:
    box: tuple[float, float, float, float]
    cls: str
    score: float


def _frame_input(gray: np.ndarray, cfg: NetConfig) -> tuple[torch.Tensor, View, tuple[int, int]]:
    h, w = gray.shape
    iw, ih = data.input_size(w, h, cfg.input_scale)
    view = View.window(0, 0, w, h, iw, ih)
    img = data.warp(gray, view, iw, ih)
    return torch.from_numpy(img)[None, None], view, (iw, ih)


def _stride(model: nn.Module) -> int:
    return int(getattr(model, "stride", 1))


@torch.no_grad()
def endpoints(model: nn.Module, cfg: NetConfig, gray: np.ndarray, dec: DecodeConfig) -> list[PointDetection]:
    x, view, _ = _frame_input(gray, cfg)
    out = model(x.to(_device(model)))
    s = _stride(model)
    found = heatmaps.peaks(out["heatmap"][0].cpu(), out["offset"][0].cpu(), dec.endpoint_threshold, dec.max_detections)
    if not found:
        return []
    px = view.invert(heatmaps.from_cells(np.array([p.cell for p in found]), s))
    return [PointDetection((float(q[0]), float(q[1])), p.score) for q, p in zip(px, found, strict=True)]


@torch.no_grad()
def knots(model: nn.Module, cfg: NetConfig, gray: np.ndarray, dec: DecodeConfig) -> list[BoxDetection]:
    x, view, (iw, ih) = _frame_input(gray, cfg)
    x = x.to(_device(model))
    if cfg.arch is Arch.MASKRCNN_RESNET50_FPN:
        fit_maskrcnn_transform(model, iw, ih)
        res = model([x[0].repeat(3, 1, 1)])[0]
        out: list[BoxDetection] = []
        for b, lab, sc in zip(res["boxes"].cpu().numpy(), res["labels"].tolist(), res["scores"].tolist(), strict=True):
            if sc < dec.knot_threshold or len(out) >= dec.max_detections:
                continue
            c = view.invert(np.array([[b[0], b[1]], [b[2], b[3]]]))
            out.append(BoxDetection((c[0, 0], c[0, 1], c[1, 0], c[1, 1]), KNOT_CLASSES[int(lab) - 1], float(sc)))
        return out
    res = model(x)
    s = _stride(model)
    found = heatmaps.peaks(
        res["heatmap"][0].cpu(), res["offset"][0].cpu(), dec.knot_threshold, dec.max_detections, res["size"][0].cpu()
    )
    out = []
    for p in found:
        assert p.size is not None
        cx, cy = heatmaps.from_cells(np.array([p.cell]), s)[0]
        bw, bh = p.size[0] * s, p.size[1] * s
        c = view.invert(np.array([[cx - bw / 2, cy - bh / 2], [cx + bw / 2, cy + bh / 2]]))
        out.append(BoxDetection((c[0, 0], c[0, 1], c[1, 0], c[1, 1]), KNOT_CLASSES[p.cls], p.score))
    return out


def fit_maskrcnn_transform(model: nn.Module, w: int, h: int) -> None:
    """Mask R-CNN's own transform resizes to its ``min_size``; ours feeds it the input size, unresized."""
    t = model.transform
    assert isinstance(t, GeneralizedRCNNTransform)
    t.min_size = (min(w, h),)
    t.max_size = max(w, h)


def _best(heat_logits: torch.Tensor, offset: torch.Tensor) -> tuple[tuple[float, float], float]:
    found = heatmaps.peaks(heat_logits, offset, 0.0, 1)
    return found[0].cell, found[0].score


@torch.no_grad()
def pull_points(
    stages: list[nn.Module], cfg: NetConfig, gray: np.ndarray, boxes: list[tuple[float, float, float, float]]
) -> list[tuple[tuple[tuple[float, float], tuple[float, float]], float]]:
    """The cascade on each knot box, batched: stage 1's best point, then stage 2's given it. Returns the two
    points in frame pixels and the product of their scores, per box."""
    if not boxes:
        return []
    size = cfg.crop_px
    windows = [data.crop_window(b, cfg.crop_margin) for b in boxes]
    views = [data.crop_view(w, size) for w in windows]
    dev = _device(stages[0])
    x1 = torch.from_numpy(np.stack([data.crop_input(gray, v, size) for v in views])).to(dev)
    out1 = stages[0](x1)
    s1, s2 = _stride(stages[0]), _stride(stages[1])
    firsts, scores1 = [], []
    for i in range(len(boxes)):
        cell, sc = _best(out1["heatmap"][i].cpu(), out1["offset"][i].cpu())
        firsts.append(heatmaps.from_cells(np.array([cell]), s1)[0])
        scores1.append(sc)
    x2 = torch.from_numpy(
        np.stack(
            [
                data.crop_input(gray, v, size, (float(p[0]), float(p[1])), cfg.sigma_px * size / w[2])
                for v, p, w in zip(views, firsts, windows, strict=True)
            ]
        )
    ).to(dev)
    out2 = stages[1](x2)
    result = []
    for i, v in enumerate(views):
        cell, sc = _best(out2["heatmap"][i].cpu(), out2["offset"][i].cpu())
        second = heatmaps.from_cells(np.array([cell]), s2)[0]
        a, b = v.invert(np.array([firsts[i], second]))
        result.append((((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))), scores1[i] * sc))
    return result


def _device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device
