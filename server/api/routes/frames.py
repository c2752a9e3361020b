"""A trial's camera frames: the list, the stored gray and depth PNGs, an overlay of what perception saw, and the
organized point cloud (base frame) as a NumPy file."""

from __future__ import annotations

import asyncio
import io
import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
from fastapi import APIRouter, HTTPException, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse
from sqlalchemy import select

from server.api.deps import Db, Digits, IdPath, Viewer, services
from server.api.schemas import MAX_INT, FrameOut
from server.api.trial_views import get_trial
from server.core import CameraModel
from server.db.models import EventRecord, FrameRecord
from server.vision import overlay

router = APIRouter(prefix="/trials", tags=["frames"])


class FrameKind(StrEnum):
    GRAY = "gray.png"
    DEPTH = "depth.png"
    OVERLAY = "overlay.png"
    POINTS = "points.npy"


def _urls(trial_id: int, n: int) -> dict[str, str]:
    return {k.name.lower(): f"/api/trials/{trial_id}/frames/{n}/{k.value}" for k in FrameKind}


@router.get("/{trial_id}/frames", response_model=list[FrameOut])
async def list_frames(trial_id: IdPath, p: Viewer, s: Db) -> list[FrameOut]:
    await get_trial(s, trial_id)
    rows = (await s.scalars(select(FrameRecord).where(FrameRecord.trial_id == trial_id).order_by(FrameRecord.n))).all()
    return [
        FrameOut(n=f.n, attempt=f.attempt, frame_id=f.frame_id, purpose=f.purpose, t=f.t, urls=_urls(trial_id, f.n))
        for f in rows
    ]


@router.get(
    "/{trial_id}/frames/{n}/{kind}",
    response_class=Response,
    responses={200: {"content": {"image/png": {}, "application/octet-stream": {}}}},
)
async def frame_file(
    trial_id: IdPath,
    n: Annotated[int, Digits, PathParam(ge=0, le=MAX_INT)],
    kind: FrameKind,
    request: Request,
    p: Viewer,
    s: Db,
) -> Response:
    await get_trial(s, trial_id)
    f = await s.scalar(select(FrameRecord).where(FrameRecord.trial_id == trial_id, FrameRecord.n == n))
    if f is None:
        raise HTTPException(404, f"trial {trial_id} has no frame {n}")
    data = services(request).settings.data_dir
    gray, depth = data / f.gray_path, data / f.depth_path
    if kind == FrameKind.GRAY:
        return _file(gray, "image/png")
    if kind == FrameKind.DEPTH:
        return _file(depth, "image/png")
    if kind == FrameKind.OVERLAY:
        events = (
            await s.scalars(
                select(EventRecord)
                .where(
                    EventRecord.trial_id == trial_id,
                    EventRecord.attempt == f.attempt,
                    EventRecord.type.in_(("perceived", "stop_checked")),
                )
                .order_by(EventRecord.id)
            )
        ).all()
        perceived = next(
            (e.payload for e in events if e.type == "perceived" and e.payload.get("frame_id") == f.frame_id), None
        )
        stop = next(
            (e.payload for e in events if e.type == "stop_checked" and e.payload.get("frame_id") == f.frame_id), None
        )
        png = await _offload(_overlay_png, gray, perceived, stop)
        return Response(png, media_type="image/png")
    body = await _offload(_points_npy, depth, gray.parent.parent / "camera.json")
    return Response(
        body,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="trial{trial_id}_frame{n}_points.npy"'},
    )


def _file(path: Path, media: str) -> FileResponse:
    if not path.is_file():
        raise HTTPException(410, f"the frame file {path.name} is no longer on disk")
    return FileResponse(path, media_type=media)


async def _offload(fn, *args):
    try:
        return await asyncio.to_thread(fn, *args)
    except FileNotFoundError as e:
        raise HTTPException(
            410, f"a file this frame needs is no longer on disk: {Path(str(e.filename)).name}"
        ) from None


def _overlay_png(gray_path: Path, perceived: dict | None, stop: dict | None) -> bytes:
    gray = cv2.imread(str(gray_path), cv2.IMREAD_GRAYSCALE)
    if gray is None:
        raise FileNotFoundError(2, "missing", str(gray_path))
    _ok, buf = cv2.imencode(".png", overlay.draw(gray, perceived, stop))
    return buf.tobytes()


def _points_npy(depth_path: Path, camera_path: Path) -> bytes:
    raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise FileNotFoundError(2, "missing", str(depth_path))
    cam_d = json.loads(camera_path.read_text())
    cam = CameraModel.from_dict(cam_d)
    pts = cam.backproject(raw.astype(np.float32) * float(cam_d.get("depth_png_scale_m", 1e-4)))
    out = io.BytesIO()
    np.save(out, pts)
    return out.getvalue()
