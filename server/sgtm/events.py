"""The trial's typed, numbered event stream (append-only). The service persists and streams these same models."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, TypeAdapter


class TrialEvent(BaseModel):
    seq: int = 0  # numbered per trial by the runner, from 0
    t: float = 0.0  # trial clock (s): robot time including perception compute


class TrialStarted(TrialEvent):
    type: Literal["trial_started"] = "trial_started"
    config: dict[str, Any]
    start_state: dict[str, Any] = Field(default_factory=dict)
    cap_s: float


class Captured(TrialEvent):
    type: Literal["captured"] = "captured"
    frame_id: int
    purpose: str  # "perceive" (between actions) or "stop_condition" (during physical tracing)


class Perceived(TrialEvent):
    type: Literal["perceived"] = "perceived"
    frame_id: int
    endpoints: list[dict[str, Any]]
    knots: list[dict[str, Any]]
    compute_s: float
    traces: list[dict[str, Any]] = Field(default_factory=list)


class StopChecked(TrialEvent):
    type: Literal["stop_checked"] = "stop_checked"
    frame_id: int
    segment: int
    remaining_m: float
    result: dict[str, Any]
    compute_s: float
    # The crop the decision counted points in: its 8 corners in the base frame (m) and in the image (px)
    crop: dict[str, list[list[float]]] = Field(default_factory=dict)


class ActionStarted(TrialEvent):
    type: Literal["action_started"] = "action_started"
    index: int
    primitive: str
    params: dict[str, Any]
    reason: str = ""
    # A recovery move: the cause of the failure it answers (no_grasp | unreachable | grasp_missed | fault | other)
    recovery: str | None = None


class PlanRefused(TrialEvent):
    """A primitive the policy chose was refused while planning (no grasp, or out of the arms' reach): the robot did
    not move, and the policy chooses again on the same frame. Not an action."""

    type: Literal["plan_refused"] = "plan_refused"
    primitive: str
    params: dict[str, Any]
    outcome: str  # no_grasp | unreachable
    detail: str = ""


class ActionFinished(TrialEvent):
    type: Literal["action_finished"] = "action_finished"
    index: int
    primitive: str
    outcome: str
    duration_s: float
    detail: dict[str, Any] = Field(default_factory=dict)
    # The trial clock since the previous action ended (the capture and perception that chose this action, then
    # the action itself), split into robot motion, camera exposures, perception and planning compute (s)
    timing: dict[str, float] = Field(default_factory=dict)


class Fault(TrialEvent):
    type: Literal["fault"] = "fault"
    kind: str
    detail: str
    primitive: str | None = None
    failure_mode: str = "F"


class GroundTruth(TrialEvent):
    type: Literal["ground_truth"] = "ground_truth"
    after_action: int  # -1 for the start state
    knot_type: str
    n_knots: int
    intervals: list[list[Any]]
    untangled: bool
    knot_boxes_px: list[list[float]] = Field(default_factory=list)
    fraction_in_workspace: float = 1.0
    fell_off_table: bool = False


class TrialFinished(TrialEvent):
    type: Literal["trial_finished"] = "trial_finished"
    reason: str  # terminated | time_cap | faults | cable_lost | cancelled
    result: dict[str, Any]
    safe_stop: bool = False  # the robot performed its safe stop (hold still) after the last command


Event = Annotated[
    TrialStarted
    | Captured
    | Perceived
    | StopChecked
    | ActionStarted
    | PlanRefused
    | ActionFinished
    | Fault
    | GroundTruth
    | TrialFinished,
    Field(discriminator="type"),
]
EVENTS: TypeAdapter[Event] = TypeAdapter(Event)


def parse_event(data: dict[str, Any] | str | bytes) -> Event:
    """One event from its dict or JSON; raises pydantic's ValidationError on anything else."""
    if isinstance(data, str | bytes):
        return EVENTS.validate_json(data)
    return EVENTS.validate_python(data)
