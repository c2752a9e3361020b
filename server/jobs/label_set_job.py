"""Generating a simulated label set as a persisted job: a worker process renders the frames (start states and
tracing views) with their ground truth; the parent stores each as an image whose suggestion is that ground
truth. A requeued job resumes: frames already stored are not rendered again."""

from __future__ import annotations

import asyncio
import json
import os
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.ext.asyncio import AsyncSession, async_sessionmaker

from server.config import Settings
from server.db.models import Image, JobStatus, LabelSet, SuggestionSource
from server.jobs.child_process import ChildProcess, child_work, supervise
from server.vision.annotation import from_sim_labels


def _child(items: list[dict[str, Any]], out_dir: str, nice: int, conn: Connection, cancel: Any) -> None:
    with child_work(conn, cancel, nice) as stop:
        from server.sim import png
        from server.sim.label_frames import FramePlan, render
        from server.sim.render import Renderer

        renderer = Renderer()
        for d in items:
            if stop.is_set():
                break
            item = FramePlan(**d)
            gray, truth = render(item, renderer)
            path = Path(out_dir) / f"{item.index:05d}.png"
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_bytes(png.encode_gray(gray))
            os.replace(tmp, path)
            h, w = gray.shape
            conn.send(("image", {"index": item.index, "file": path.name, "width": w, "height": h, "labels": truth}))


async def _generated(s: AsyncSession, set_id: int) -> set[int]:
    """The frame indices of the set's simulated frames already stored (frames added from trials aside)."""
    rows = await s.scalars(select(Image.frame_n).where(Image.label_set_id == set_id, Image.trial_id.is_(None)))
    return {int(n) for n in rows if n is not None}


def set_dir(settings: Settings, set_id: int) -> Path:
    return settings.data_dir / "label_sets" / str(set_id)


async def run_label_set(
    sm: async_sessionmaker, settings: Settings, set_id: int, cancel: asyncio.Event
) -> tuple[JobStatus, str | None]:
    """Render the set's missing frames and store them; the job's outcome."""
    from server.sim.label_frames import plan

    async with sm() as s:
        ls = await s.get(LabelSet, set_id)
        if ls is None:
            return JobStatus.FAILED, f"label set {set_id} is gone"
        src = dict(ls.source)
        done = await _generated(s, set_id)
    want = plan(int(src["n"]), list(src["tiers"]), int(src["seed"]))
    items = [p.describe() for p in want if p.index not in done]
    out = set_dir(settings, set_id)
    out.mkdir(parents=True, exist_ok=True)
    error: str | None = None

    async def handle(kind: str, payload: Any) -> None:
        nonlocal error
        if kind == "error":
            error = str(payload)
            return
        if kind != "image":
            return
        w, h = int(payload["width"]), int(payload["height"])
        doc = from_sim_labels(payload["labels"], w, h).to_doc()
        labels_path = out / f"{payload['index']:05d}.labels.json"
        await asyncio.to_thread(labels_path.write_text, json.dumps(payload["labels"]))
        async with sm() as s, s.begin():
            if int(payload["index"]) in await _generated(s, set_id):
                return  # a frame an earlier attempt stored
            s.add(
                Image(
                    label_set_id=set_id,
                    path=str((out / payload["file"]).relative_to(settings.data_dir)),
                    width=w,
                    height=h,
                    frame_n=int(payload["index"]),
                    suggestion=doc,
                    suggestion_source=SuggestionSource.SIM,
                )
            )

    proc = ChildProcess(_child, (items, str(out), settings.worker_nice), name="sgtm-label-set")
    code = await supervise(proc, cancel, settings.cancel_grace_s, handle)
    async with sm() as s:
        stored = len(await _generated(s, set_id))
    if stored >= len(want):
        return JobStatus.SUCCEEDED, None
    if cancel.is_set():
        return JobStatus.CANCELLED, None
    return JobStatus.FAILED, error or f"the label-set process exited with code {code} after {stored} frames"
