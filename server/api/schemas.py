"""Request and response models of the API. Requests forbid unknown fields and use strict types, so a wrong
field or type is a 422 naming it."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StrictInt, field_validator, model_validator

from server.core import Knot, Position, Separation, Tightness
from server.db.models import Role
from server.db.usernames import normalise_username, username_problem
from server.sgtm.policy import POLICIES
from server.vision.backends import BACKENDS

MAX_INT = 2**31 - 1
Mode = Literal["A", "B", "C", "D", "E", "F"]


def _strict_int(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"must be an integer, not {type(v).__name__}")
    return v


Tier = Annotated[Literal[0, 1, 2], BeforeValidator(_strict_int)]


class RequestBody(BaseModel):
    """Every request body: unknown fields refused, strict types (no ``"60"`` or ``true`` for a number), strings
    stripped, NUL refused."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True, strict=True)

    @field_validator("*", mode="after")
    @classmethod
    def _no_nul(cls, v: Any) -> Any:
        # PostgreSQL refuses NUL in text; SQLite would store it: refuse it on both, naming the field
        if isinstance(v, str) and "\x00" in v:
            raise ValueError("must not contain NUL characters")
        return v


def _known(value: str | None, options, what: str) -> str | None:
    if value is not None and value not in options:
        raise ValueError(f"unknown {what} {value!r}; choose from {', '.join(sorted(options))}")
    return value


class TrialCreate(RequestBody):
    tier: Tier
    seed: StrictInt | None = Field(None, ge=0, le=MAX_INT, description="omitted: a random seed, stored")
    knot: Knot | None = Field(None, strict=False)  # enums arrive as their JSON values
    tightness: Tightness | None = Field(None, strict=False)
    position: Position | None = Field(None, strict=False, description="tier 1 only")
    separation: Separation | None = Field(None, strict=False, description="tier 2 only")
    policy: str = "sgtm1"
    perception: str = "classical"
    backend: Literal["sim", "robot"] | None = Field(None, description="omitted: the service's default backend")
    time_cap_s: float | None = Field(None, gt=0, le=7200, description="omitted: the paper's cap for the tier")

    _policy = field_validator("policy")(lambda v: _known(v, POLICIES, "policy"))
    _perception = field_validator("perception")(lambda v: _known(v, BACKENDS, "perception backend"))

    @model_validator(mode="after")
    def _tier_fields(self) -> TrialCreate:
        if self.tier == 0 and (self.knot or self.tightness):
            raise ValueError("tier 0 has no knots: knot and tightness do not apply")
        if self.position is not None and self.tier != 1:
            raise ValueError("position applies to tier 1 only")
        if self.separation is not None and self.tier != 2:
            raise ValueError("separation applies to tier 2 only")
        return self


class BatchCreate(RequestBody):
    tiers: list[Tier] = Field([0, 1, 2], min_length=1, max_length=3)
    per_tier: StrictInt = Field(12, ge=1, le=100)
    seed: StrictInt = Field(0, ge=0, le=MAX_INT - 100)
    policy: str = "sgtm1"
    perception: str = "classical"
    time_cap_s: float | None = Field(None, gt=0, le=7200)

    _policy = field_validator("policy")(lambda v: _known(v, POLICIES, "policy"))
    _perception = field_validator("perception")(lambda v: _known(v, BACKENDS, "perception backend"))

    @field_validator("tiers")
    @classmethod
    def _unique(cls, v: list[int]) -> list[int]:
        if len(set(v)) != len(v):
            raise ValueError("tiers must not repeat")
        return v


class FailureCreate(RequestBody):
    mode: Mode
    note: str = Field("", max_length=4000)
    refers_to: StrictInt | None = Field(None, ge=1, le=MAX_INT, description="an automatic record's id")
    verdict: Literal["confirm", "override"] | None = None

    @model_validator(mode="after")
    def _pair(self) -> FailureCreate:
        if (self.refers_to is None) != (self.verdict is None):
            raise ValueError("refers_to and verdict go together: confirm or override an automatic record")
        return self


class Login(RequestBody):
    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=256)


def _username(v: Any) -> Any:
    if not isinstance(v, str):
        return v  # the str type names the problem
    name = normalise_username(v)
    problem = username_problem(name)
    if problem is not None:
        raise ValueError(problem)
    return name


class UserCreate(RequestBody):
    username: Annotated[str, BeforeValidator(_username)] = Field(
        description="letters, digits and _ . - (NFKC-normalised); unique without regard to case"
    )
    password: str = Field(min_length=8, max_length=256)
    role: Role = Field(Role.VIEWER, strict=False)


class UserPatch(RequestBody):
    password: str | None = Field(None, min_length=8, max_length=256)
    role: Role | None = Field(None, strict=False)
    active: bool | None = Field(None, strict=True)


class TokenCreate(RequestBody):
    name: str = Field(min_length=1, max_length=100)
    role: Role | None = Field(None, strict=False, description="at most your own role; omitted: your role")
    expires_in_days: float | None = Field(None, gt=0, le=3650)


# ---------------------------------------------------------------------- responses
class UserOut(BaseModel):
    id: int
    username: str
    role: Role
    active: bool
    created_at: datetime


class MeOut(UserOut):
    auth: Literal["session", "token"]
    csrf_token: str | None = None  # the session's CSRF token (only right after login)


class TokenOut(BaseModel):
    id: int
    name: str
    prefix: str
    role: Role
    created_at: datetime
    expires_at: datetime | None
    last_used_at: datetime | None
    revoked: bool


class TokenCreated(TokenOut):
    token: str = Field(description="shown once; only its hash is stored")


class FailureOut(BaseModel):
    id: int
    mode: str
    source: str
    note: str
    author: str | None
    refers_to: int | None
    verdict: str | None
    created_at: datetime


class TrialOut(BaseModel):
    id: int
    status: str
    tier: int
    knot: str | None
    tightness: str | None
    position: str | None
    separation: str | None
    seed: int
    policy: str
    perception: str
    backend: str
    time_cap_s: float | None
    batch_id: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    attempt: int
    error: str | None
    cancel_requested: bool
    actions: int
    current_primitive: str | None
    clock_s: float
    result: dict[str, Any] | None
    failure_modes: list[str] = Field(description="effective modes: automatic ones not overridden, plus operators'")
    worker: str | None = Field(None, description="the worker that runs or ran the latest attempt: [name@]host:pid")


class TrialPage(BaseModel):
    items: list[TrialOut]
    total: int
    limit: int
    offset: int


class EventOut(BaseModel):
    id: int
    attempt: int
    seq: int
    type: str
    t: float
    payload: dict[str, Any]
    created_at: datetime


class FrameOut(BaseModel):
    n: int
    attempt: int
    frame_id: int
    purpose: str
    t: float
    urls: dict[str, str]


class BatchOut(BaseModel):
    id: int
    params: dict[str, Any]
    created_at: datetime
    progress: dict[str, int]
    trial_ids: list[int]
    tables: dict[str, Any]
