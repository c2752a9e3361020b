"""Request and response bodies of training runs."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field, StrictInt, model_validator

from server.api.schemas import MAX_INT, RequestBody
from server.vision.learned.config import DEFAULT_ARCH, ROLE_ARCHS, Arch, Role

RoleName = Literal["endpoints", "knots", "pullpoints"]


class TrainingRunCreate(RequestBody):
    role: RoleName
    label_set_id: StrictInt = Field(ge=1, le=MAX_INT)
    arch: str | None = Field(None, description="omitted: the role's compact CPU network")
    epochs: StrictInt = Field(30, ge=1, le=10_000)
    batch_size: StrictInt = Field(8, ge=1, le=256)
    seed: StrictInt = Field(0, ge=0, le=MAX_INT)
    val_fraction: float = Field(0.2, ge=0.0, lt=1.0)
    max_minutes: float | None = Field(None, gt=0, le=7 * 24 * 60)
    threads: StrictInt | None = Field(None, ge=1, le=256, description="torch threads in the training process")

    @model_validator(mode="after")
    def _arch_fits_role(self) -> TrainingRunCreate:
        role = Role(self.role)
        allowed = [a.value for a in ROLE_ARCHS[role]]
        if self.arch is None:
            self.arch = DEFAULT_ARCH[role].value
        elif self.arch not in allowed:
            raise ValueError(f"arch {self.arch!r} cannot detect {self.role}; choose {', '.join(allowed)}")
        Arch(self.arch)
        return self


class TrainingRunOut(BaseModel):
    id: int
    job_id: int
    status: str
    role: str
    arch: str
    label_set_id: int | None
    params: dict[str, Any]
    progress: dict[str, Any]
    history: list[dict[str, Any]]
    dataset_hash: str | None
    model_id: int | None
    error: str | None
    created_by: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
