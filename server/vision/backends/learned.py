"""The learned backend: the trained networks of each role, with the classical detector (or the analytic pull
points) standing in for any role the config leaves to it. Tracing and the stop condition are the paper's
analytic methods, as in every backend. torch is imported only when the backend is built."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from server.vision import endpoints as endpoint_detector
from server.vision import knots as knot_detector
from server.vision.backends.base import PerceptionBackend, PerceptionConfig
from server.vision.backends.classical import ClassicalPerception
from server.vision.frame import Frame
from server.vision.learned.config import DecodeConfig, Role
from server.vision.learned.shipped import ModelRef, shipped
from server.vision.percept import Keypoint, KnotDetection, Percept
from server.vision.skeleton import prune_spurs, skeletonize

SPUR_PX = ClassicalPerception.SPUR_PX
SNAP_PX = 12  # ours: a predicted pull point moves to the nearest cable pixel within this (paper: projected)


@dataclass(frozen=True)
class LearnedConfig:
    """Which detector plays each role (mixing is allowed), and the decoding thresholds."""

    endpoints: Literal["learned", "classical"] = "learned"
    knots: Literal["learned", "classical"] = "learned"
    pull_points: Literal["learned", "analytic"] = "learned"
    decode: DecodeConfig = field(default_factory=DecodeConfig)
    # a model's own operating threshold (chosen on its validation images when it was trained) over ``decode``'s
    model_thresholds: bool = True
    device: str | None = None  # None: CUDA when present, else the CPU
    threads: int | None = None  # torch threads; None keeps torch's choice

    def roles(self) -> list[Role]:
        """The roles that need a trained model."""
        out = []
        if self.endpoints == "learned":
            out.append(Role.ENDPOINTS)
        if self.knots == "learned":
            out.append(Role.KNOTS)
        if self.pull_points == "learned":
            out.append(Role.PULLPOINTS)
        return out


class LearnedPerception(PerceptionBackend):
    name = "learned"

    def __init__(
        self,
        cfg: PerceptionConfig | None = None,
        learned: LearnedConfig | None = None,
        models: Mapping[Role, ModelRef] | None = None,
    ) -> None:
        super().__init__(cfg)
        import torch

        from server.vision.learned.model_file import ModelFile

        self.learned = learned or LearnedConfig()
        if self.learned.threads:
            torch.set_num_threads(self.learned.threads)
        device = self.learned.device or ("cuda" if torch.cuda.is_available() else "cpu")
        refs = dict(models) if models is not None else shipped()
        self.models: dict[Role, ModelRef] = {}
        self._nets: dict[Role, tuple[Any, list[Any]]] = {}
        self._decode: dict[Role, DecodeConfig] = {}
        for role in self.learned.roles():
            ref = refs.get(role)
            if ref is None:
                raise ValueError(
                    f"no {role.value} model: train one (sgtm train {role.value}) and activate it, or leave the "
                    f"role to the classical detector"
                )
            mf = ModelFile.load(ref.path, ref.sha256)
            if mf.net.role is not role:
                raise ValueError(f"{ref.path} holds a model for {mf.net.role.value}, not for {role.value}")
            self.models[role] = ref
            self._nets[role] = (mf.net, mf.networks(device))
            base = self.learned.decode
            self._decode[role] = mf.decode(base) if self.learned.model_thresholds else base

    def describe(self) -> dict[str, Any]:
        """The models in use, for a trial's record."""
        return {r.value: ref.to_dict() for r, ref in self.models.items()}

    def _skeleton(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        mask = self.mask(frame)
        return mask, prune_spurs(skeletonize(mask), SPUR_PX)

    def _learned_endpoints(self, frame: Frame, mask: np.ndarray) -> list[Keypoint]:
        from server.vision.learned import predict

        net, (model,) = self._nets[Role.ENDPOINTS]
        out = []
        h, w = frame.shape
        for d in predict.endpoints(model, net, frame.gray, self._decode[Role.ENDPOINTS]):
            u, v = min(max(round(d.px[0]), 0), w - 1), min(max(round(d.px[1]), 0), h - 1)
            p = endpoint_detector.cable_point(frame, mask, v, u, self.cfg.endpoints.depth_window_px)
            point = (float(p[0]), float(p[1]), float(p[2])) if p is not None else None
            out.append(Keypoint(d.px, d.score, point))
        return out

    def _learned_knots(self, frame: Frame) -> list[KnotDetection]:
        from server.vision.learned import predict

        net, (model,) = self._nets[Role.KNOTS]
        h, w = frame.shape
        out = []
        for d in predict.knots(model, net, frame.gray, self._decode[Role.KNOTS]):
            x0, y0, x1, y1 = d.box
            box = (max(0.0, x0), max(0.0, y0), min(w - 1.0, x1), min(h - 1.0, y1))
            if box[2] - box[0] >= 2 and box[3] - box[1] >= 2:
                out.append(KnotDetection(box, d.cls, d.score, ((0.0, 0.0), (0.0, 0.0))))
        return out

    def pull_points_for(self, frame: Frame, kn: list[KnotDetection]) -> list[KnotDetection]:
        """The knots with pull points from this backend's pull-point source (the network, or the analytic
        method), whichever detector found the boxes: the pull-point benchmark's way in."""
        mask, skel = self._skeleton(frame)
        return self._pull_points(frame, mask, skel, kn)

    def _pull_points(
        self, frame: Frame, mask: np.ndarray, skel: np.ndarray, kn: list[KnotDetection]
    ) -> list[KnotDetection]:
        if not kn:
            return kn
        if self.learned.pull_points == "analytic":
            return [
                KnotDetection(
                    k.box, k.cls, k.score, knot_detector.pull_points_in_box(frame, mask, skel, k.box, self.cfg.knots)
                )
                for k in kn
            ]
        from server.vision.learned import predict

        net, stages = self._nets[Role.PULLPOINTS]
        preds = predict.pull_points(stages, net, frame.gray, [k.box for k in kn])
        vs, us = np.nonzero(mask)
        cable = np.stack([us, vs], axis=1).astype(np.float64) if len(us) else np.zeros((0, 2))
        return [
            KnotDetection(k.box, k.cls, k.score, (_snap(a, cable), _snap(b, cable)))
            for k, ((a, b), _) in zip(kn, preds, strict=True)
        ]

    def perceive(self, frame: Frame) -> Percept:
        t0 = time.perf_counter()
        mask, skel = self._skeleton(frame)
        t1 = time.perf_counter()
        if self.learned.endpoints == "learned":
            eps = self._learned_endpoints(frame, mask)
        else:
            eps = endpoint_detector.detect(frame, mask, skel, self.cfg.endpoints)
        t2 = time.perf_counter()
        if self.learned.knots == "learned":
            kn = self._pull_points(frame, mask, skel, self._learned_knots(frame))
        else:
            kn = knot_detector.detect(frame, mask, skel, self.cfg.knots)
            if self.learned.pull_points == "learned":
                kn = self._pull_points(frame, mask, skel, kn)
        t3 = time.perf_counter()
        timing = {
            "segment": (t1 - t0) * 1e3,
            "endpoints": (t2 - t1) * 1e3,
            "knots": (t3 - t2) * 1e3,
            "total": (t3 - t0) * 1e3,
        }
        return Percept(eps, kn, timing)

    def endpoints(self, frame: Frame) -> list[Keypoint]:
        mask = self.mask(frame)
        if self.learned.endpoints == "learned":
            return self._learned_endpoints(frame, mask)
        return endpoint_detector.detect(frame, mask, prune_spurs(skeletonize(mask), SPUR_PX), self.cfg.endpoints)


def _snap(p: tuple[float, float], cable: np.ndarray) -> tuple[float, float]:
    """The nearest cable pixel to a predicted point, if one lies within ``SNAP_PX``."""
    if not len(cable):
        return p
    d = np.hypot(cable[:, 0] - p[0], cable[:, 1] - p[1])
    i = int(np.argmin(d))
    return (float(cable[i, 0]), float(cable[i, 1])) if d[i] <= SNAP_PX else p
