"""The classical backend: no training, works on real captures. Threshold mask, skeleton, ends and crossings."""

from __future__ import annotations

import time

from server.vision import endpoints as endpoint_detector
from server.vision import knots as knot_detector
from server.vision.backends.base import PerceptionBackend
from server.vision.frame import Frame
from server.vision.percept import Keypoint, Percept
from server.vision.skeleton import prune_spurs, skeletonize


class ClassicalPerception(PerceptionBackend):
    name = "classical"
    SPUR_PX = 12  # skeleton side branches shorter than this are thinning artefacts

    def _skeleton(self, frame: Frame):
        mask = self.mask(frame)
        return mask, prune_spurs(skeletonize(mask), self.SPUR_PX)

    def perceive(self, frame: Frame) -> Percept:
        t0 = time.perf_counter()
        mask = self.mask(frame)
        t1 = time.perf_counter()
        skel = prune_spurs(skeletonize(mask), self.SPUR_PX)
        t2 = time.perf_counter()
        eps = endpoint_detector.detect(frame, mask, skel, self.cfg.endpoints)
        t3 = time.perf_counter()
        kn = knot_detector.detect(frame, mask, skel, self.cfg.knots)
        t4 = time.perf_counter()
        timing = {
            "segment": (t1 - t0) * 1e3,
            "skeleton": (t2 - t1) * 1e3,
            "endpoints": (t3 - t2) * 1e3,
            "knots": (t4 - t3) * 1e3,
            "total": (t4 - t0) * 1e3,
        }
        return Percept(eps, kn, timing)

    def endpoints(self, frame: Frame) -> list[Keypoint]:
        mask, skel = self._skeleton(frame)
        return endpoint_detector.detect(frame, mask, skel, self.cfg.endpoints)
