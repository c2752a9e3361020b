"""The service's tables: accounts, jobs and trials with their events, frames and failure modes, batches, and the
labelling/training tables (label sets, their images with one labelling document each, the model registry)."""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Boolean, Enum, Float, ForeignKey, Index, Integer, String, Text, UniqueConstraint, text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from server.db.base import Base, UTCDateTime, utcnow


def _enum(cls: type[enum.Enum], name: str) -> Enum:
    """A portable string enum: VARCHAR plus a CHECK constraint on both databases."""
    return Enum(
        cls,
        name=name,
        native_enum=False,
        create_constraint=True,
        length=16,
        values_callable=lambda e: [m.value for m in e],
        validate_strings=True,
    )


class Role(enum.StrEnum):
    VIEWER = "viewer"
    LABELER = "labeler"
    OPERATOR = "operator"
    ADMIN = "admin"

    @property
    def rank(self) -> int:
        return list(Role).index(self)

    def allows(self, needed: Role) -> bool:
        return self.rank >= needed.rank


class JobKind(enum.StrEnum):
    SIM_TRIAL = "sim_trial"
    ROBOT_TRIAL = "robot_trial"
    LABEL_SET = "label_set"  # simulated frames generated into a label set
    TRAIN = "train"  # a training run of a perception network
    SUGGEST = "suggest"  # the active models pre-annotate a label set's images


class JobStatus(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"  # the job ran to its end and stored a result (the trial's outcome is in the result)
    FAILED = "failed"  # an error kept the job from producing a result
    CANCELLED = "cancelled"
    INTERRUPTED = "interrupted"  # a crash left it running; never retried automatically

    @property
    def finished(self) -> bool:
        return self not in (JobStatus.QUEUED, JobStatus.RUNNING)


class FailureSource(enum.StrEnum):
    AUTO = "auto"  # the simulator's rules (server/sgtm/failures.py)
    OPERATOR = "operator"


class Verdict(enum.StrEnum):
    CONFIRM = "confirm"
    OVERRIDE = "override"


class ImageStatus(enum.StrEnum):
    UNLABELLED = "unlabelled"
    LABELLED = "labelled"
    REVIEWED = "reviewed"


class SuggestionSource(enum.StrEnum):
    SIM = "sim"  # the simulator's ground truth of the frame
    MODEL = "model"  # a trained network's prediction


class User(Base):
    __tablename__ = "users"
    # "Admin" and "admin" are one name: usernames are ASCII, so SQL's lower() folds them on every database
    __table_args__ = (Index("uq_users_username_lower", text("lower(username)"), unique=True),)
    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)  # NFKC; ASCII (server/db/usernames.py)
    password_hash: Mapped[str] = mapped_column(String(255))
    role: Mapped[Role] = mapped_column(_enum(Role, "role"))
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class UserSession(Base):
    """A browser login. The cookie holds a random id; only its hash is stored, and so is the CSRF token's."""

    __tablename__ = "user_sessions"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    csrf_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    user: Mapped[User] = relationship(lazy="joined")


class ApiToken(Base):
    """A script's bearer token: shown once, stored as SHA-256 with a short prefix to recognise it by."""

    __tablename__ = "api_tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(100))
    prefix: Mapped[str] = mapped_column(String(16))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[Role | None] = mapped_column(_enum(Role, "token_role"))  # None: the user's role
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    last_used_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    user: Mapped[User] = relationship(lazy="joined")


ONE_RUNNING_ROBOT = "kind = 'robot_trial' AND status = 'running'"


class Job(Base):
    """A unit of work for the runner, claimed atomically: a trial (sim_trial, robot_trial) or the generation of a
    simulated label set (label_set)."""

    __tablename__ = "jobs"
    __table_args__ = (
        Index("ix_jobs_status_priority", "status", "priority", "id"),
        # One robot, so one running robot trial across every worker: the database refuses a second claim
        Index(
            "uq_jobs_one_running_robot",
            "kind",
            unique=True,
            sqlite_where=text(ONE_RUNNING_ROBOT),
            postgresql_where=text(ONE_RUNNING_ROBOT),
        ),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[JobKind] = mapped_column(_enum(JobKind, "job_kind"))
    status: Mapped[JobStatus] = mapped_column(_enum(JobStatus, "job_status"), default=JobStatus.QUEUED)
    priority: Mapped[int] = mapped_column(Integer, default=0)  # lower runs first
    params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    error: Mapped[str | None] = mapped_column(Text)
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer, default=2)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    worker_id: Mapped[str | None] = mapped_column(String(128))
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class Batch(Base):
    """The paper's protocol (N trials per tier) launched as one group."""

    __tablename__ = "batches"
    id: Mapped[int] = mapped_column(primary_key=True)
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    trials: Mapped[list[Trial]] = relationship(back_populates="batch", lazy="raise")


class Trial(Base):
    __tablename__ = "trials"
    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), unique=True)
    batch_id: Mapped[int | None] = mapped_column(ForeignKey("batches.id", ondelete="SET NULL"), index=True)
    tier: Mapped[int] = mapped_column(Integer, index=True)
    knot: Mapped[str | None] = mapped_column(String(16))
    tightness: Mapped[str | None] = mapped_column(String(16))
    position: Mapped[str | None] = mapped_column(String(16))
    separation: Mapped[str | None] = mapped_column(String(16))
    seed: Mapped[int] = mapped_column(Integer)
    policy: Mapped[str] = mapped_column(String(32))
    perception: Mapped[str] = mapped_column(String(32))
    backend: Mapped[str] = mapped_column(String(16))
    time_cap_s: Mapped[float | None] = mapped_column(Float)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # Live progress, updated as events arrive, so lists need not scan events.
    actions: Mapped[int] = mapped_column(Integer, default=0)
    current_primitive: Mapped[str | None] = mapped_column(String(32))
    clock_s: Mapped[float] = mapped_column(Float, default=0.0)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    # The live 3-D view, wherever its worker runs: {"url": "ws://host:port", "state": "live" | "closing",
    # "worker": id}; None when there is none. The web process's relay connects to it.
    viewer: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    job: Mapped[Job] = relationship(lazy="joined")
    batch: Mapped[Batch | None] = relationship(back_populates="trials", lazy="raise")


class EventRecord(Base):
    """One trial event, append-only. ``id`` orders all events and is the SSE event id; ``seq`` is the trial
    runner's number within one attempt."""

    __tablename__ = "trial_events"
    __table_args__ = (UniqueConstraint("trial_id", "attempt", "seq", name="uq_trial_events_trial_attempt_seq"),)
    id: Mapped[int] = mapped_column(primary_key=True, autoincrement=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    attempt: Mapped[int] = mapped_column(Integer)
    seq: Mapped[int] = mapped_column(Integer)
    type: Mapped[str] = mapped_column(String(32))
    t: Mapped[float] = mapped_column(Float)
    payload: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class FrameRecord(Base):
    """A captured camera frame; the pixels are files under the trial's directory."""

    __tablename__ = "frames"
    __table_args__ = (UniqueConstraint("trial_id", "n", name="uq_frames_trial_n"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    n: Mapped[int] = mapped_column(Integer)  # 0, 1, ... over the trial (all attempts)
    attempt: Mapped[int] = mapped_column(Integer)
    frame_id: Mapped[int] = mapped_column(Integer)  # the camera's id within the attempt
    purpose: Mapped[str] = mapped_column(String(32))
    gray_path: Mapped[str] = mapped_column(String(512))  # relative to the data directory
    depth_path: Mapped[str] = mapped_column(String(512))
    t: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class FailureRecord(Base):
    """A failure mode A–F for a trial: automatic (simulator rules) or an operator's entry, which may confirm or
    override an automatic one."""

    __tablename__ = "failure_records"
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    mode: Mapped[str] = mapped_column(String(1))
    source: Mapped[FailureSource] = mapped_column(_enum(FailureSource, "failure_source"))
    note: Mapped[str] = mapped_column(Text, default="")
    author_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    refers_to_id: Mapped[int | None] = mapped_column(ForeignKey("failure_records.id", ondelete="SET NULL"))
    verdict: Mapped[Verdict | None] = mapped_column(_enum(Verdict, "verdict"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    author: Mapped[User | None] = relationship(lazy="joined")


class LabelSet(Base):
    """Images to label for training, from stored trial frames, generated by the simulator, or added later. Its
    status follows its generation job (none: ready)."""

    __tablename__ = "label_sets"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    source: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # the request's source, as given
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"))  # generating it
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    author: Mapped[User | None] = relationship(lazy="joined")
    job: Mapped[Job | None] = relationship(lazy="joined")


class Image(Base):
    """One image of a label set and its labelling document (``server/vision/annotation.py``), edited with
    optimistic concurrency (``version``) and leased to one labeller at a time."""

    __tablename__ = "images"
    __table_args__ = (Index("ix_images_set_status", "label_set_id", "status"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    label_set_id: Mapped[int] = mapped_column(ForeignKey("label_sets.id", ondelete="CASCADE"), index=True)
    path: Mapped[str] = mapped_column(String(512))  # the PNG, relative to the data directory
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    trial_id: Mapped[int | None] = mapped_column(ForeignKey("trials.id", ondelete="SET NULL"))
    frame_n: Mapped[int | None] = mapped_column(Integer)
    split: Mapped[str] = mapped_column(String(16), default="train")
    status: Mapped[ImageStatus] = mapped_column(_enum(ImageStatus, "image_status"), default=ImageStatus.UNLABELLED)
    annotation: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    suggestion: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    suggestion_source: Mapped[SuggestionSource | None] = mapped_column(_enum(SuggestionSource, "suggestion_source"))
    version: Mapped[int] = mapped_column(Integer, default=1)
    labelled_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    reviewed_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    leased_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    lease_until: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)

    # Every UPDATE carries "AND version = <the version read>", so of two writers that read the same version only
    # the first commits (the other gets StaleDataError); the application bumps it when the document changes.
    __mapper_args__ = {"version_id_col": version, "version_id_generator": False}  # noqa: RUF012


class ModelSource(enum.StrEnum):
    TRAINED = "trained"  # by a training run of this service
    SHIPPED = "shipped"  # with the package (``models/``), imported on first start
    IMPORTED = "imported"  # a file a person brought (``sgtm models import``)


class ModelEntry(Base):
    """The model registry: one trained network (its file under the data directory, checked by sha256), what it
    was trained on and how it validated. At most one model per role is active; the learned backend uses it."""

    __tablename__ = "models"
    __table_args__ = (
        UniqueConstraint("sha256", name="uq_models_sha256"),
        Index(
            "uq_models_active_role",
            "role",
            unique=True,
            sqlite_where=text("active"),
            postgresql_where=text("active"),
        ),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    role: Mapped[str] = mapped_column(String(16))  # endpoints | knots | pullpoints
    arch: Mapped[str] = mapped_column(String(32))
    name: Mapped[str] = mapped_column(String(100))
    path: Mapped[str] = mapped_column(String(512))  # relative to the data directory
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(Integer)
    source: Mapped[ModelSource] = mapped_column(_enum(ModelSource, "model_source"))
    training_run_id: Mapped[int | None] = mapped_column(ForeignKey("training_runs.id", ondelete="SET NULL"))
    dataset_hash: Mapped[str | None] = mapped_column(String(64))
    code: Mapped[str | None] = mapped_column(String(48))
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    meta: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # seed, training config, data source
    active: Mapped[bool] = mapped_column(Boolean, default=False)
    activated_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class TrainingRun(Base):
    """One training of a role's network, run by its job; progress and each epoch's figures as it goes."""

    __tablename__ = "training_runs"
    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    arch: Mapped[str] = mapped_column(String(32))
    label_set_id: Mapped[int | None] = mapped_column(ForeignKey("label_sets.id", ondelete="SET NULL"))
    params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # epochs, seed, batch size, limits
    progress: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # epoch, step, total steps, loss
    history: Mapped[list[Any]] = mapped_column(JSON, default=list)  # one entry per finished epoch
    dataset_hash: Mapped[str | None] = mapped_column(String(64))
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    job: Mapped[Job] = relationship(lazy="joined")
