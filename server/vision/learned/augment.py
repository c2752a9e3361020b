"""Augmentations for a top-down gray camera: flips, quarter turns, small scale changes (one affine, applied to the
image and its labels together), and brightness, contrast and sensor noise."""

from __future__ import annotations

import numpy as np

from server.vision.learned.config import AugmentConfig


def geometric(rng: np.random.Generator, w: int, h: int, cfg: AugmentConfig) -> np.ndarray:
    """A random 2 x 3 affine of a ``w`` x ``h`` input onto itself, about its centre. Quarter turns only where
    the input is square (a frame turned by 90° would change its shape); a half turn otherwise."""
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    m = np.eye(2)
    if cfg.flip and rng.random() < 0.5:
        m = np.diag([-1.0, 1.0]) @ m
    if cfg.rot90:
        turns = int(rng.integers(4)) if w == h else 2 * int(rng.integers(2))
        rot = np.array([[0.0, -1.0], [1.0, 0.0]])
        m = np.linalg.matrix_power(rot, turns) @ m
    if cfg.scale:
        m = float(rng.uniform(1 - cfg.scale, 1 + cfg.scale)) * m
    return np.hstack([m, (c - m @ c)[:, None]])


def photometric(rng: np.random.Generator, img: np.ndarray, cfg: AugmentConfig) -> np.ndarray:
    """Brightness, contrast and Gaussian noise on a float image in [0, 1]."""
    out = img
    if cfg.contrast:
        mean = float(out.mean())
        out = (out - mean) * float(rng.uniform(1 - cfg.contrast, 1 + cfg.contrast)) + mean
    if cfg.brightness:
        out = out + float(rng.uniform(-cfg.brightness, cfg.brightness))
    if cfg.noise_std:
        out = out + rng.normal(0.0, cfg.noise_std, out.shape).astype(np.float32)
    return np.clip(out, 0.0, 1.0).astype(np.float32)
