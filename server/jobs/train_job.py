"""A training run as a persisted job: the parent freezes the label set into a COCO snapshot (once, so a resumed
run trains on the same data), a niced worker process trains from it and reports each step and epoch, and the
parent stores the progress, publishes it to the run's live stream and registers the finished model. A cancelled
or crashed run resumes from its checkpoint."""

from __future__ import annotations

import asyncio
import json
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.ext.asyncio import async_sessionmaker

from server.config import Settings
from server.db.models import Image, JobStatus, ModelEntry, ModelSource, SuggestionSource, TrainingRun
from server.jobs.bus import EventBus
from server.jobs.child_process import ChildProcess, child_work, supervise
from server.vision.label_formats import LabelledImage, to_coco

SNAPSHOT = "dataset.json"
PROGRESS_EVERY_S = 1.0  # a step's progress is stored at most this often; every epoch's figures always
BUS_OFFSET = 1 << 40  # training runs publish on the bus under ids no trial has


def run_dir(settings: Settings, run_id: int) -> Path:
    return settings.data_dir / "training_runs" / str(run_id)


def bus_key(run_id: int) -> int:
    return BUS_OFFSET + run_id


def _child(params: dict[str, Any], folder: str, nice: int, conn: Connection, cancel: Any) -> None:
    with child_work(conn, cancel, nice) as stop:
        from server.vision.learned.config import Arch, NetConfig, Role, TrainConfig
        from server.vision.learned.data import load_coco
        from server.vision.learned.training import Trainer

        samples = load_coco(Path(folder) / SNAPSHOT)
        role = Role(params["role"])
        net = NetConfig.default(role, Arch(params["arch"]))
        cfg = TrainConfig(
            epochs=int(params["epochs"]),
            batch_size=int(params["batch_size"]),
            seed=int(params["seed"]),
            val_fraction=float(params["val_fraction"]),
            max_minutes=params.get("max_minutes"),
            threads=params.get("threads"),
        )
        meta = {"label_set": params.get("label_set_id"), "training_run": params.get("run_id")}
        trainer = Trainer(net, cfg, samples, Path(folder), meta=meta)
        last = 0.0

        def progress(p) -> None:
            nonlocal last
            now = time.monotonic()
            if p.epoch_end:
                conn.send(("epoch", p.to_dict()))
            elif now - last >= PROGRESS_EVERY_S:
                conn.send(("progress", p.to_dict()))
                last = now

        result = trainer.run(on_progress=progress, should_stop=stop.is_set)
        conn.send(("done", result.to_dict()))


async def write_snapshot(sm: async_sessionmaker, settings: Settings, run: TrainingRun) -> Path:
    """The run's data as a COCO file naming each image's file: people's labels, else the simulator's truth."""
    folder = run_dir(settings, run.id)
    path = folder / SNAPSHOT
    if path.exists():
        return path
    async with sm() as s:
        rows = list(await s.scalars(select(Image).where(Image.label_set_id == run.label_set_id).order_by(Image.id)))
    images = []
    for img in rows:
        doc = img.annotation
        if doc is None and img.suggestion_source is SuggestionSource.SIM:
            doc = img.suggestion
        images.append(LabelledImage(img.id, img.width, img.height, annotation=doc))
    coco = to_coco(f"training run {run.id}", images)
    for entry in coco["images"]:
        row = next(r for r in rows if r.id == entry["id"])
        entry["file_name"] = str((settings.data_dir / row.path).resolve())
    folder.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(SNAPSHOT + ".tmp")
    await asyncio.to_thread(tmp.write_text, json.dumps(coco))
    tmp.replace(path)
    return path


async def run_training(
    sm: async_sessionmaker, settings: Settings, bus: EventBus, run_id: int, cancel: asyncio.Event
) -> tuple[JobStatus, str | None]:
    """Train the run's network (resuming its checkpoint), store its progress, register the model; the outcome."""
    async with sm() as s:
        run = await s.get(TrainingRun, run_id)
        if run is None:
            return JobStatus.FAILED, f"training run {run_id} is gone"
    await write_snapshot(sm, settings, run)
    params = {**run.params, "role": run.role, "arch": run.arch, "label_set_id": run.label_set_id, "run_id": run.id}
    error: str | None = None
    result: dict[str, Any] | None = None

    async def handle(kind: str, payload: Any) -> None:
        nonlocal error, result
        if kind == "error":
            error = str(payload)
            return
        async with sm() as s, s.begin():
            r = await s.get(TrainingRun, run_id)
            assert r is not None
            if kind in ("progress", "epoch"):
                keys = ("epoch", "epochs", "step", "total_steps", "loss", "resumed_from_step")
                r.progress = {k: payload[k] for k in keys}
            if kind == "epoch":
                r.history = [*[h for h in r.history if h.get("epoch") != payload["epoch"]], payload]
            if kind == "done":
                result = payload
                r.dataset_hash = payload["dataset_hash"]
                r.progress = {
                    **r.progress,
                    "status": payload["status"],
                    "step": payload["step"],
                    "resumed_from_step": payload["resumed_from_step"],
                    "metrics": payload["metrics"],
                }
        bus.publish(bus_key(run_id))

    proc = ChildProcess(_child, (params, str(run_dir(settings, run_id)), settings.worker_nice), name="sgtm-train")
    code = await supervise(proc, cancel, settings.cancel_grace_s, handle)
    if result is None:
        if cancel.is_set():
            return JobStatus.CANCELLED, None
        return JobStatus.FAILED, error or f"the training process exited with code {code}"
    if result["status"] == "cancelled":
        return JobStatus.CANCELLED, None
    if not result.get("model_path"):  # the time limit came before the first epoch's end: resumable
        return JobStatus.CANCELLED, "the time limit came before an epoch finished; resume it with more time"
    from server.jobs.model_registry import register

    model_path = result.get("model_path")
    if model_path:
        async with sm() as s:
            known = await s.scalar(select(ModelEntry.id).where(ModelEntry.training_run_id == run_id))
        if known is None:
            await register(
                sm,
                settings.data_dir,
                Path(model_path),
                ModelSource.TRAINED,
                name=f"{run.role} {run.arch} run {run_id}",
                training_run_id=run_id,
                created_by=run.created_by,
                sha256=result["sha256"],
            )
    bus.publish(bus_key(run_id))
    return JobStatus.SUCCEEDED, None
