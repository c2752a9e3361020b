"""Pre-annotating a label set with the active models, as a job: a niced worker process runs the networks on each
image that nobody has labelled and sends back a suggestion document (endpoints, knot boxes with class and pull
points); the parent stores each as the image's suggestion from a model. The simulator's own truth is kept unless
asked to be replaced; a labelled image is never touched."""

from __future__ import annotations

import asyncio
import logging
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.ext.asyncio import async_sessionmaker

from server.config import Settings
from server.db.models import Image, JobStatus, SuggestionSource
from server.jobs.child_process import ChildProcess, child_work, supervise

log = logging.getLogger("sgtm.jobs")


def suggestion(gray: Any, nets: dict[str, Any], decode: dict[str, Any]) -> dict[str, Any]:
    """The models' predictions on one gray image as a labelling document (checked against the image); ``decode``
    holds each role's decoding, with its model's operating threshold."""
    from server.vision.annotation import validate_annotation
    from server.vision.learned import predict

    h, w = gray.shape
    clip = lambda v, hi: min(max(float(v), 0.0), float(hi))  # noqa: E731
    eps = []
    if "endpoints" in nets:
        cfg, (model,) = nets["endpoints"]
        found = predict.endpoints(model, cfg, gray, decode["endpoints"])
        eps = [{"x": clip(d.px[0], w), "y": clip(d.px[1], h)} for d in found]
    knots: list[dict[str, Any]] = []
    if "knots" in nets:
        cfg, (model,) = nets["knots"]
        boxes = []
        for d in predict.knots(model, cfg, gray, decode["knots"]):
            x0, y0, x1, y1 = clip(d.box[0], w), clip(d.box[1], h), clip(d.box[2], w), clip(d.box[3], h)
            if x1 - x0 >= 1 and y1 - y0 >= 1:
                boxes.append(((x0, y0, x1, y1), d.cls))
        pulls: list[Any] = [None] * len(boxes)
        if "pullpoints" in nets and boxes:
            pcfg, stages = nets["pullpoints"]
            pulls = [p for p, _ in predict.pull_points(stages, pcfg, gray, [b for b, _ in boxes])]
        for (box, cls), pp in zip(boxes, pulls, strict=True):
            inside = pp is not None and all(box[0] <= x <= box[2] and box[1] <= y <= box[3] for x, y in pp)
            knots.append({"box": list(box), "class": cls, "pull_points": [list(p) for p in pp] if inside else None})
    return validate_annotation({"endpoints": eps, "knots": knots}, w, h).to_doc()


def _child(items: list[tuple[int, str]], models: dict[str, dict], nice: int, conn: Connection, cancel: Any) -> None:
    with child_work(conn, cancel, nice) as stop:
        import cv2

        from server.vision.learned.config import DecodeConfig
        from server.vision.learned.model_file import ModelFile

        nets, decode = {}, {}
        for role, ref in models.items():
            mf = ModelFile.load(Path(ref["path"]), ref.get("sha256"))
            nets[role] = (mf.net, mf.networks())
            decode[role] = mf.decode(DecodeConfig())
        for image_id, path in items:
            if stop.is_set():
                break
            gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
            if gray is None:
                conn.send(("skipped", {"image_id": image_id, "reason": f"{path} is missing or unreadable"}))
                continue
            conn.send(("suggestion", {"image_id": image_id, "doc": suggestion(gray, nets, decode)}))


async def run_suggestions(
    sm: async_sessionmaker, settings: Settings, params: dict[str, Any], cancel: asyncio.Event
) -> tuple[JobStatus, str | None]:
    """Suggest for the set's unlabelled images (those with the simulator's truth only if ``replace_sim``)."""
    set_id, replace_sim = int(params["label_set_id"]), bool(params.get("replace_sim", False))
    models: dict[str, dict] = params["models"]
    async with sm() as s:
        q = select(Image.id, Image.path).where(Image.label_set_id == set_id, Image.annotation.is_(None))
        if not replace_sim:
            q = q.where((Image.suggestion_source.is_(None)) | (Image.suggestion_source == SuggestionSource.MODEL))
        rows = (await s.execute(q.order_by(Image.id))).all()
    items = [(int(i), str((settings.data_dir / p).resolve())) for i, p in rows]
    if not items:
        return JobStatus.SUCCEEDED, None
    error: str | None = None
    done = 0

    async def handle(kind: str, payload: Any) -> None:
        nonlocal error, done
        if kind == "error":
            error = str(payload)
        if kind == "skipped":  # an unreadable file: named in the log, the others still get suggestions
            log.warning("suggestions: image %s skipped: %s", payload["image_id"], payload["reason"])
            done += 1
        if kind != "suggestion":
            return
        async with sm() as s, s.begin():
            # a person's labels win: an image labelled meanwhile keeps its document and gets no suggestion
            await s.execute(
                update(Image)
                .where(Image.id == payload["image_id"], Image.annotation.is_(None))
                .values(suggestion=payload["doc"], suggestion_source=SuggestionSource.MODEL)
                .execution_options(synchronize_session=False)
            )
        done += 1

    proc = ChildProcess(_child, (items, models, settings.worker_nice), name="sgtm-suggest")
    code = await supervise(proc, cancel, settings.cancel_grace_s, handle)
    if done == len(items):
        return JobStatus.SUCCEEDED, None
    if cancel.is_set():
        return JobStatus.CANCELLED, None
    return (
        JobStatus.FAILED,
        error or f"the suggestion process exited with code {code} after {done} of {len(items)} images",
    )
