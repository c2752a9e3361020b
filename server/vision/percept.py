"""What perception returns: endpoints, knot detections, tracing results and the stop condition's verdict.

``to_dict`` gives the schema ``sgtm perceive`` prints (pixels as [u, v] = [column, row]).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

TRACE_PATH_POINTS = 64  # a logged trace keeps at most this many of its pixels: enough to draw, small to store


def _px(p: np.ndarray | tuple[float, float]) -> list[float]:
    return [round(float(p[0]), 2), round(float(p[1]), 2)]


def _xyz(v: list[float]) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)  # a wrong length raises ValueError, which names the schema
    return x, y, z


def _box(v: list[float]) -> tuple[float, float, float, float]:
    u0, v0, u1, v1 = (float(c) for c in v)
    return u0, v0, u1, v1


def _pull_points(v: list[list[float]]) -> tuple[tuple[float, float], tuple[float, float]]:
    a, b = v
    return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))


@dataclass(frozen=True)
class Keypoint:
    """An endpoint detection: pixel (u, v), its 3-D point in the base frame when depth is valid, and a score."""

    px: tuple[float, float]
    score: float
    point: tuple[float, float, float] | None = None

    def to_dict(self) -> dict:
        d: dict = {"px": _px(self.px), "score": round(float(self.score), 4)}
        if self.point is not None:
            d["point"] = [round(float(x), 5) for x in self.point]
        return d


@dataclass(frozen=True)
class KnotDetection:
    """A knot: box (u0, v0, u1, v1), class overhand | figure8, score, and two pull points for dual-cage separation."""

    box: tuple[float, float, float, float]
    cls: str
    score: float
    pull_points: tuple[tuple[float, float], tuple[float, float]]

    def to_dict(self) -> dict:
        return {
            "box": [round(float(x), 2) for x in self.box],
            "class": self.cls,
            "score": round(float(self.score), 4),
            "pull_points": [_px(p) for p in self.pull_points],
        }

    @property
    def center(self) -> np.ndarray:
        return np.array([(self.box[0] + self.box[2]) / 2, (self.box[1] + self.box[3]) / 2])


@dataclass
class Percept:
    endpoints: list[Keypoint] = field(default_factory=list)
    knots: list[KnotDetection] = field(default_factory=list)
    timing_ms: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "endpoints": [e.to_dict() for e in self.endpoints],
            "knots": [k.to_dict() for k in self.knots],
            "timing_ms": {k: round(v, 3) for k, v in self.timing_ms.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> Percept:
        """Parse the perceive schema (and ``labels.json``, which extends it); raises ValueError on bad input."""
        try:
            eps = [
                Keypoint(
                    (float(e["px"][0]), float(e["px"][1])),
                    float(e.get("score", 1.0)),
                    _xyz(e["point"]) if e.get("point") is not None else None,
                )
                for e in d["endpoints"]
            ]
            knots = [
                KnotDetection(
                    _box(k["box"]),
                    str(k["class"]),
                    float(k.get("score", 1.0)),
                    _pull_points(k["pull_points"]),
                )
                for k in d["knots"]
            ]
        except (KeyError, TypeError, IndexError, ValueError) as e:
            raise ValueError(f"not in the perception schema ({e.__class__.__name__}: {e})") from e
        return cls(eps, knots, dict(d.get("timing_ms", {})))


class StopDecision(enum.StrEnum):
    """The physical-tracing stop condition's verdict (paper §IV-C)."""

    ENDPOINT = "endpoint"
    KNOT = "knot"
    STRAIGHT = "straight"


@dataclass(frozen=True)
class StopResult:
    decision: StopDecision
    n_points: int  # points in the crop
    components: tuple[int, ...]  # connected components per slice, top slice first
    knot_points_needed: int  # the density-scaled thresholds actually used
    dense_points_needed: int
    endpoint_distance_m: float | None = None  # to the nearest endpoint inside the cube, if one was

    def to_dict(self) -> dict:
        return {
            "decision": self.decision.value,
            "n_points": self.n_points,
            "components": list(self.components),
            "knot_points_needed": self.knot_points_needed,
            "dense_points_needed": self.dense_points_needed,
            "endpoint_distance_m": self.endpoint_distance_m,
        }


class TraceEnd(enum.StrEnum):
    CROSSING = "crossing"  # the frontier bled across another cable segment
    END_OF_MASK = "end_of_mask"  # the search ran out of cable (the other end, or a gap in the mask)


@dataclass(frozen=True)
class TraceResult:
    """Visual tracing from an endpoint: the traced path, where and why it stopped, the grasp for physical tracing."""

    path: np.ndarray  # K x 2 pixels (u, v) from the endpoint, in order
    end: TraceEnd
    stop_px: tuple[float, float]
    grasp_px: tuple[float, float]
    direction: tuple[float, float]  # unit slide direction in the image at the grasp, toward the stop

    def to_dict(self) -> dict:
        return {
            "end": self.end.value,
            "stop_px": _px(self.stop_px),
            "grasp_px": _px(self.grasp_px),
            "direction": [round(float(x), 4) for x in self.direction],
            "path_px": len(self.path),
            "path": [_px(q) for q in self.path[:: max(1, -(-len(self.path) // TRACE_PATH_POINTS))]],
        }
