"""What the primitives are named, take and return: the typed dispatch keys, parameters, outcomes and the frame a
primitive was chosen on."""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from server.vision.frame import Frame


class Primitive(enum.StrEnum):
    """The five SGTM primitives (paper §IV-B); the values are the names events and the service store."""

    REIDEMEISTER = "reidemeister"
    SHAKE = "shake"
    PHYSICAL_TRACE = "physical_trace"
    ISOLATE_KNOT = "isolate_knot"
    DUAL_CAGE = "dual_cage_separate"


class Outcome(enum.StrEnum):
    OK = "ok"
    NO_GRASP = "no_grasp"  # the planner found no graspable cable point
    UNREACHABLE = "unreachable"  # grasps were found, but the arms cannot make the primitive's motions
    GRASP_MISSED = "grasp_missed"  # the jaws closed on no cable
    FORCE_STOP = "force_stop"  # the load passed the force limit: stopped and reset (dual-cage)
    KNOT_FOUND = "knot_found"  # tracing stopped at a knot; the arms still hold the cable
    ENDPOINT_REACHED = "endpoint_reached"  # tracing reached the far end: the cable is verified untangled
    TRACE_LOST = "trace_lost"  # tracing ran past the cable's length without seeing the end
    FAULT = "fault"  # a robot fault (set by the trial loop)
    TIMEOUT = "timeout"  # the trial clock ran out during the primitive (set by the trial loop)
    CANCELLED = "cancelled"  # an operator cancelled the trial during the primitive (set by the trial loop)


# Failures a recovery shake answers. NO_GRASP and UNREACHABLE are refusals at planning time (the robot did not move)
FAILED = frozenset({Outcome.NO_GRASP, Outcome.UNREACHABLE, Outcome.GRASP_MISSED, Outcome.FAULT})


@dataclass
class PrimitiveOutcome:
    status: Outcome
    detail: dict[str, Any] = field(default_factory=dict)


class PrimitiveParams(ABC):
    """Parameters of one primitive; the class names the primitive it parametrises, so a decision is dispatched by
    its parameters' type."""

    primitive: ClassVar[Primitive]

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The parameters as the ``action_started`` event logs them."""


@dataclass
class Scene:
    """The frame a primitive was chosen on: the planner's input."""

    frame: Frame
    mask: np.ndarray
    endpoints_px: tuple[tuple[float, float], ...] = ()  # detected endpoints: the jaws keep off their plugs
