"""The oracle backend: detections from simulator ground truth, with configurable misses, false positives and
pixel noise, to emulate imperfect detectors (and to bound what better perception could buy)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from server.core import Knot
from server.vision.backends.base import PerceptionBackend, PerceptionConfig
from server.vision.frame import Frame
from server.vision.percept import Keypoint, KnotDetection, Percept


@dataclass(frozen=True)
class OracleConfig:
    endpoint_miss_rate: float = 0.0  # probability each true endpoint is dropped
    knot_miss_rate: float = 0.0
    endpoint_false_positives: float = 0.0  # mean spurious endpoints per frame (Poisson), on the cable mask
    knot_false_positives: float = 0.0  # mean spurious knot boxes per frame
    pixel_noise_px: float = 0.0  # Gaussian sigma added to every detected pixel
    false_box_px: float = 60.0  # side of a spurious knot box
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("endpoint_miss_rate", "knot_miss_rate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1]")
        if min(self.endpoint_false_positives, self.knot_false_positives, self.pixel_noise_px) < 0:
            raise ValueError("false-positive rates and pixel noise must be >= 0")


class OraclePerception(PerceptionBackend):
    name = "oracle"
    needs_ground_truth = True

    def __init__(self, cfg: PerceptionConfig | None = None, oracle: OracleConfig | None = None) -> None:
        super().__init__(cfg)
        self.oracle = oracle or OracleConfig()
        self._rng = np.random.default_rng(self.oracle.seed)

    def _jitter(self, px) -> tuple[float, float]:
        s = self.oracle.pixel_noise_px
        d = self._rng.normal(0.0, s, 2) if s > 0 else np.zeros(2)
        return float(px[0] + d[0]), float(px[1] + d[1])

    def _point_at(self, frame: Frame, px: tuple[float, float]) -> tuple[float, float, float] | None:
        h, w = frame.shape
        u, v = round(px[0]), round(px[1])
        if 0 <= u < w and 0 <= v < h and frame.depth[v, u] > 0:
            return tuple(float(x) for x in frame.points[v, u])  # type: ignore[return-value]
        return None

    def perceive(self, frame: Frame) -> Percept:
        if frame.truth is None:
            raise ValueError("the oracle backend needs simulator ground truth (labels.json) with the frame")
        t0 = time.perf_counter()
        o = self.oracle
        eps: list[Keypoint] = []
        for e in frame.truth["endpoints"]:
            if not e.get("visible", True) or self._rng.random() < o.endpoint_miss_rate:
                continue
            px = self._jitter(e["px"])
            eps.append(Keypoint(px, 1.0, tuple(e["point"]) if e.get("point") else self._point_at(frame, px)))
        knots: list[KnotDetection] = []
        for k in frame.truth["knots"]:
            if self._rng.random() < o.knot_miss_rate:
                continue
            a, b = (self._jitter(p) for p in k["pull_points"])
            knots.append(KnotDetection(tuple(k["box"]), k["class"], 1.0, (a, b)))
        n_ep = self._rng.poisson(o.endpoint_false_positives) if o.endpoint_false_positives else 0
        n_kn = self._rng.poisson(o.knot_false_positives) if o.knot_false_positives else 0
        if n_ep or n_kn:
            vs, us = np.nonzero(self.mask(frame))
            h, w = frame.shape
            for _ in range(n_ep if len(vs) else 0):
                k = int(self._rng.integers(len(vs)))
                px = (float(us[k]), float(vs[k]))
                eps.append(Keypoint(px, 0.5, self._point_at(frame, px)))
            for _ in range(n_kn if len(vs) else 0):
                k = int(self._rng.integers(len(vs)))
                c, half = np.array([us[k], vs[k]], dtype=float), o.false_box_px / 2
                box = (
                    max(0.0, c[0] - half),
                    max(0.0, c[1] - half),
                    min(w - 1.0, c[0] + half),
                    min(h - 1.0, c[1] + half),
                )
                cls = Knot.OVERHAND if self._rng.random() < 0.5 else Knot.FIGURE8
                knots.append(KnotDetection(box, cls, 0.5, ((c[0] - 10, c[1]), (c[0] + 10, c[1]))))
        return Percept(eps, knots, {"total": (time.perf_counter() - t0) * 1e3})
