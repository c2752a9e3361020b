"""Cable mask by intensity threshold (paper §III-A: a light-gray cable on a black table), cleaned up."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class SegmentationConfig:
    threshold: int = 100  # gray level; the cable reads ~180, the black foam ~15, the grippers ~70
    min_area_px: int = 40  # drop specks smaller than this
    close_px: int = 3  # morphological closing fills single-pixel holes from dropout and noise


def segment(gray: np.ndarray, cfg: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """Boolean H x W cable mask."""
    mask: np.ndarray = (gray > cfg.threshold).astype(np.uint8)
    if cfg.close_px > 1:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((cfg.close_px, cfg.close_px), np.uint8))
    if cfg.min_area_px > 1:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        keep = np.zeros(n, dtype=bool)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= cfg.min_area_px
        return keep[labels]
    return mask.astype(bool)
