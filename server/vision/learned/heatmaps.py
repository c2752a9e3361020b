"""Heatmap targets, their losses and their decoding. A network sees an image through an affine ``View`` of the
frame; an output cell ``u`` covers network-input pixels ``[u * stride, (u + 1) * stride)``. Pixel centres are
integer coordinates throughout, as in OpenCV and in the labelling document.

The targets are NumPy; only the losses and the decoding import torch, when they run, so loading and checking a
dataset (``sgtm train``'s argument errors) does not pay for importing it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class View:
    """Frame pixels to network-input pixels: ``p_in = A @ [x, y, 1]`` (2 x 3)."""

    matrix: np.ndarray

    @classmethod
    def window(cls, x0: float, y0: float, w: float, h: float, out_w: int, out_h: int) -> View:
        """The frame area ``[x0, x0 + w) x [y0, y0 + h)`` resized onto an ``out_w`` x ``out_h`` input."""
        kx, ky = out_w / w, out_h / h
        return cls(np.array([[kx, 0.0, (0.5 - x0) * kx - 0.5], [0.0, ky, (0.5 - y0) * ky - 0.5]]))

    def then(self, m: np.ndarray) -> View:
        """This view followed by the input-space affine ``m`` (2 x 3)."""
        a = np.vstack([self.matrix, [0.0, 0.0, 1.0]])
        b = np.vstack([m, [0.0, 0.0, 1.0]])
        return View((b @ a)[:2])

    def apply(self, pts: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        return pts @ self.matrix[:, :2].T + self.matrix[:, 2]

    def invert(self, pts: np.ndarray) -> np.ndarray:
        a = np.vstack([self.matrix, [0.0, 0.0, 1.0]])
        inv = np.linalg.inv(a)[:2]
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        return pts @ inv[:, :2].T + inv[:, 2]

    def box(self, box: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """The axis-aligned box around a frame box's corners in input pixels."""
        x0, y0, x1, y1 = box
        c = self.apply(np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]))
        return float(c[:, 0].min()), float(c[:, 1].min()), float(c[:, 0].max()), float(c[:, 1].max())


def to_cells(pts_in: np.ndarray, stride: int) -> np.ndarray:
    return (np.asarray(pts_in, dtype=np.float64).reshape(-1, 2) + 0.5) / stride


def from_cells(cells: np.ndarray, stride: int) -> np.ndarray:
    return np.asarray(cells, dtype=np.float64).reshape(-1, 2) * stride - 0.5


@dataclass
class Targets:
    """Targets of one image on an ``h`` x ``w`` output grid."""

    heatmap: np.ndarray  # K x h x w in [0, 1], 1 exactly at each object's cell
    offset: np.ndarray  # 2 x h x w, the object's position within its cell
    size: np.ndarray  # 2 x h x w, log width and height in cells (boxes only)
    mask: np.ndarray  # h x w, 1 where an object's cell carries offset and size targets


def encode(
    cells: np.ndarray,
    classes: np.ndarray,
    n_classes: int,
    shape: tuple[int, int],
    sigma_cells: float | np.ndarray,
    sizes: np.ndarray | None = None,
) -> Targets:
    """Gaussian peaks at ``cells`` (N x 2, continuous x, y in cells) on their class channels; objects outside the
    grid are left out."""
    h, w = shape
    heat = np.zeros((n_classes, h, w), np.float32)
    offset = np.zeros((2, h, w), np.float32)
    size = np.zeros((2, h, w), np.float32)
    mask = np.zeros((h, w), np.float32)
    sig = np.broadcast_to(np.asarray(sigma_cells, dtype=np.float64), (len(cells),))
    ys, xs = np.mgrid[0:h, 0:w]
    for i, (cx, cy) in enumerate(np.asarray(cells, dtype=np.float64).reshape(-1, 2)):
        ix, iy = int(np.floor(cx)), int(np.floor(cy))
        if not (0 <= ix < w and 0 <= iy < h):
            continue
        s = max(float(sig[i]), 0.5)
        g = np.exp(-((xs - ix) ** 2 + (ys - iy) ** 2) / (2 * s * s)).astype(np.float32)
        k = int(classes[i])
        heat[k] = np.maximum(heat[k], g)
        offset[:, iy, ix] = (cx - ix, cy - iy)
        if sizes is not None:
            size[:, iy, ix] = np.log(np.maximum(sizes[i], 1e-3))
        mask[iy, ix] = 1.0
    return Targets(heat, offset, size, mask)


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, normalised by the number of objects (at least one)."""
    import torch

    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    neg = 1.0 - pos
    pos_loss = -torch.log(p) * (1 - p) ** alpha * pos
    neg_loss = -torch.log(1 - p) * p**alpha * (1 - target) ** beta * neg
    n = pos.sum().clamp(min=1.0)
    return (pos_loss.sum() + neg_loss.sum()) / n


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """L1 over the cells in ``mask`` (B x h x w), averaged over them."""
    from torch.nn import functional

    m = mask.unsqueeze(1).expand_as(pred)
    n = mask.sum().clamp(min=1.0)
    return (functional.l1_loss(pred * m, target * m, reduction="sum")) / (n * pred.shape[1])


@dataclass(frozen=True)
class Peak:
    cls: int
    cell: tuple[float, float]  # continuous x, y in cells, offset applied
    score: float
    size: tuple[float, float] | None = None  # width, height in cells


def peaks(
    heat_logits: torch.Tensor,
    offset: torch.Tensor,
    threshold: float,
    k: int,
    size: torch.Tensor | None = None,
) -> list[Peak]:
    """Local maxima (3 x 3) of one image's heatmaps (K x h x w) above ``threshold``, best ``k`` first."""
    import torch
    from torch.nn import functional

    prob = torch.sigmoid(heat_logits)
    keep = prob == functional.max_pool2d(prob.unsqueeze(0), 3, stride=1, padding=1)[0]
    prob = prob * keep
    _, h, w = prob.shape
    scores, idx = prob.flatten().topk(min(k, prob.numel()))
    out: list[Peak] = []
    for s, i in zip(scores.tolist(), idx.tolist(), strict=True):
        if s < threshold:
            break
        c, rem = divmod(i, h * w)
        y, x = divmod(rem, w)
        ox, oy = float(offset[0, y, x]), float(offset[1, y, x])
        sz = None
        if size is not None:
            sz = (float(torch.exp(size[0, y, x])), float(torch.exp(size[1, y, x])))
        out.append(Peak(c, (x + ox, y + oy), float(s), sz))
    return out


def gaussian_channel(shape: tuple[int, int], at_px: tuple[float, float], sigma_px: float) -> np.ndarray:
    """An ``h`` x ``w`` image with a unit Gaussian at ``at_px`` (the cascade's conditioning channel)."""
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w]
    return np.exp(-((xs - at_px[0]) ** 2 + (ys - at_px[1]) ** 2) / (2 * sigma_px**2)).astype(np.float32)
