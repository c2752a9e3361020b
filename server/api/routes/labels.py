"""Labelling: label sets (from trial frames, from the simulator, or empty), their images with one labelling
document each, edited under optimistic concurrency (ETag / If-Match) and leased to one labeller at a time,
review, and COCO / Label Studio export and import."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import APIRouter, Body, Header, HTTPException, Query, Request, Response
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm.exc import StaleDataError

from server.api.deps import Db, Digits, IdPath, Labeler, Operator, Viewer, services
from server.api.label_schemas import (
    FrameRef,
    ImageItem,
    ImageOut,
    ImagePage,
    ImportOut,
    LabelSetCreate,
    LabelSetOut,
    SimSource,
    TrialsSource,
)
from server.api.quotas import admit_jobs
from server.db.base import utcnow
from server.db.label_queries import (
    IMAGE_STATUSES,
    SetCounts,
    lease_next,
    leased_to_other,
    page_of_images,
    set_counts,
    set_status,
    trial_frames,
)
from server.db.models import (
    FrameRecord,
    Image,
    ImageStatus,
    Job,
    JobKind,
    LabelSet,
    Role,
    SuggestionSource,
    Trial,
    User,
)
from server.jobs import model_registry
from server.vision import label_formats
from server.vision.annotation import validate_annotation
from server.vision.image_files import png_size

router = APIRouter(tags=["labelling"])
MAX_PAGE = 200


# ---------------------------------------------------------------------------------------------------- helpers
async def _names(s: AsyncSession, ids: set[int | None]) -> dict[int, str]:
    wanted = {i for i in ids if i is not None}
    if not wanted:
        return {}
    rows = await s.execute(select(User.id, User.username).where(User.id.in_(wanted)))
    return {uid: name for uid, name in rows}


async def _get_set(s: AsyncSession, set_id: int) -> LabelSet:
    ls = await s.get(LabelSet, set_id, populate_existing=True)  # fresh author and job, after a commit too
    if ls is None:
        raise HTTPException(404, f"no label set {set_id}")
    return ls


async def _get_image(s: AsyncSession, image_id: int) -> Image:
    img = await s.get(Image, image_id)
    if img is None:
        raise HTTPException(404, f"no image {image_id}")
    return img


def _set_out(ls: LabelSet, counts: SetCounts) -> LabelSetOut:
    job: Job | None = ls.job
    status = set_status(job)
    return LabelSetOut(
        id=ls.id,
        name=ls.name,
        description=ls.description,
        status=status,
        source=ls.source,
        images_total=counts.total,
        images_labelled=counts.labelled,
        images_reviewed=counts.reviewed,
        error=job.error if job is not None and status == "failed" else None,
        created_by=ls.author.username if ls.author else None,
        created_at=ls.created_at,
    )


async def _one_set_out(s: AsyncSession, ls: LabelSet) -> LabelSetOut:
    return _set_out(ls, (await set_counts(s, [ls.id]))[ls.id])


async def _image_out(s: AsyncSession, img: Image) -> ImageOut:
    names = await _names(s, {img.labelled_by, img.reviewed_by, img.leased_by})
    live_lease = img.lease_until is not None and img.lease_until > utcnow()
    return ImageOut(
        id=img.id,
        label_set_id=img.label_set_id,
        width=img.width,
        height=img.height,
        status=img.status.value,
        annotation=img.annotation,
        suggestion=img.suggestion,
        suggestion_source=img.suggestion_source.value if img.suggestion_source else None,
        version=img.version,
        labelled_by=names.get(img.labelled_by) if img.labelled_by else None,
        reviewed_by=names.get(img.reviewed_by) if img.reviewed_by else None,
        leased_by=names.get(img.leased_by) if img.leased_by and live_lease else None,
        lease_until=img.lease_until if live_lease else None,
        trial_id=img.trial_id,
        frame_n=img.frame_n,
        image_url=f"/api/images/{img.id}/image.png",
    )


async def _fresh_image(s: AsyncSession, image_id: int) -> Image:
    img = await s.get(Image, image_id, populate_existing=True)
    if img is None:
        raise HTTPException(404, f"image {image_id} was deleted")
    return img


async def _stale(s: AsyncSession, img: Image, if_match: str) -> JSONResponse:
    """412: the version the client edited is not the image's; the body holds the image as it is now."""
    out = await _image_out(s, img)
    body = {"detail": f"image {img.id} changed since version {if_match}: it is at version {img.version}"}
    return JSONResponse({**body, "current": jsonable_encoder(out)}, status_code=412, headers={"ETag": _etag(img)})


async def _commit_or_409(s: AsyncSession, what: str) -> None:
    """Commit, or 409 when another request changed an image in between (nothing of this one is stored)."""
    try:
        await s.commit()
    except StaleDataError:
        await s.rollback()
        raise HTTPException(
            409, f"{what}: an image changed while this request ran; nothing was stored, try again"
        ) from None


def _etag(img: Image) -> str:
    return f'"{img.version}"'


def _matches(img: Image, if_match: str) -> bool:
    return if_match.strip() in (_etag(img), str(img.version), f"W/{_etag(img)}")


def _with_etag(out: ImageOut, img: Image, status_code: int = 200) -> JSONResponse:
    return JSONResponse(jsonable_encoder(out), status_code=status_code, headers={"ETag": _etag(img)})


def _invalid(e: ValidationError, prefix: tuple[str | int, ...] = ("body",)) -> RequestValidationError:
    return RequestValidationError(
        [{**err, "loc": (*prefix, *err["loc"])} for err in e.errors(include_url=False, include_context=False)]
    )


async def _frame_image(s: AsyncSession, request: Request, ls: LabelSet, f: FrameRecord) -> Image:
    data = services(request).settings.data_dir
    try:
        w, h = await asyncio.to_thread(png_size, data / f.gray_path)
    except (OSError, ValueError) as e:
        raise HTTPException(410, f"trial {f.trial_id} frame {f.n}: its image file is unreadable ({e})") from None
    return Image(label_set_id=ls.id, path=f.gray_path, width=w, height=h, trial_id=f.trial_id, frame_n=f.n)


# ------------------------------------------------------------------------------------------------ label sets
@router.post("/label-sets", response_model=LabelSetOut, status_code=201, summary="Create a label set")
async def create_label_set(body: LabelSetCreate, request: Request, p: Labeler, s: Db) -> LabelSetOut:
    if await s.scalar(select(LabelSet.id).where(LabelSet.name == body.name)) is not None:
        raise HTTPException(409, f"name: a label set named {body.name!r} exists")
    svc = services(request)
    ls = LabelSet(name=body.name, description=body.description, source=body.source.model_dump(), created_by=p.id)
    src = body.source
    if isinstance(src, TrialsSource):
        found = set((await s.scalars(select(Trial.id).where(Trial.id.in_(src.trial_ids)))).all())
        missing = sorted(set(src.trial_ids) - found)
        if missing:
            raise HTTPException(422, f"source.trial_ids: no trial {', '.join(map(str, missing))}")
        frames = await trial_frames(s, src.trial_ids, src.every)
        if not frames:
            raise HTTPException(422, "source.trial_ids: these trials have no stored frames yet")
        s.add(ls)
        await s.flush()
        s.add_all([await _frame_image(s, request, ls, f) for f in frames])
    elif isinstance(src, SimSource):
        ls.job = Job(
            kind=JobKind.LABEL_SET, params={"label_set": body.name}, max_attempts=svc.settings.sim_max_attempts
        )
        s.add(ls)
        await s.flush()
        await admit_jobs(s, svc.settings, p.id, 1)
    else:
        s.add(ls)
    await s.commit()
    if isinstance(src, SimSource) and svc.runner is not None:
        svc.runner.wake()
    return await _one_set_out(s, await _get_set(s, ls.id))


@router.get("/label-sets", response_model=list[LabelSetOut], summary="Every label set with its progress")
async def list_label_sets(p: Viewer, s: Db) -> list[LabelSetOut]:
    sets = (await s.scalars(select(LabelSet).order_by(LabelSet.id.desc()))).all()
    counts = await set_counts(s, [ls.id for ls in sets])
    return [_set_out(ls, counts[ls.id]) for ls in sets]


@router.get("/label-sets/{set_id}", response_model=LabelSetOut, summary="A label set with its progress")
async def get_label_set(set_id: IdPath, p: Viewer, s: Db) -> LabelSetOut:
    return await _one_set_out(s, await _get_set(s, set_id))


@router.get("/label-sets/{set_id}/images", response_model=ImagePage, summary="A page of the set's images")
async def list_images(
    set_id: IdPath,
    p: Viewer,
    s: Db,
    status: Annotated[str | None, Query(description=" | ".join(IMAGE_STATUSES))] = None,
    limit: Annotated[int, Digits, Query(ge=1, le=MAX_PAGE)] = 50,
    offset: Annotated[int, Digits, Query(ge=0, le=2**31 - 1)] = 0,
) -> ImagePage:
    await _get_set(s, set_id)
    if status is not None and status not in IMAGE_STATUSES:
        raise HTTPException(422, f"status: unknown status {status!r}; choose from {', '.join(IMAGE_STATUSES)}")
    rows, total = await page_of_images(s, set_id, status, limit, offset)
    names = await _names(s, {r.labelled_by for r in rows})
    items = [
        ImageItem(
            id=r.id,
            width=r.width,
            height=r.height,
            status=r.status.value,
            labelled_by=names.get(r.labelled_by) if r.labelled_by else None,
            updated_at=r.updated_at,
        )
        for r in rows
    ]
    return ImagePage(items=items, total=total, limit=limit, offset=offset)


@router.get(
    "/label-sets/{set_id}/next",
    response_model=ImageOut,
    summary="Lease the next unlabelled image nobody else holds",
    responses={404: {"description": "every unlabelled image is leased or none is left"}},
)
async def next_image(
    set_id: IdPath,
    request: Request,
    p: Labeler,
    s: Db,
    skip: Annotated[
        int | None, Digits, Query(ge=1, le=2**31 - 1, description="an image to pass over (its lease ends)")
    ] = None,
) -> JSONResponse:
    await _get_set(s, set_id)
    img = await lease_next(s, set_id, p.id, utcnow(), services(request).settings.label_lease_s, skip=skip)
    if img is None:
        raise HTTPException(404, f"label set {set_id} has no unlabelled image that nobody else holds")
    return _with_etag(await _image_out(s, img), img)


@router.post(
    "/label-sets/{set_id}/images", response_model=ImageOut, status_code=201, summary="Add a trial's frame to the set"
)
async def add_frame(set_id: IdPath, body: FrameRef, request: Request, p: Labeler, s: Db) -> JSONResponse:
    ls = await _get_set(s, set_id)
    if set_status(ls.job) == "generating":
        raise HTTPException(409, f"label set {set_id} is still being generated; add frames once it is ready")
    f = await s.scalar(select(FrameRecord).where(FrameRecord.trial_id == body.trial_id, FrameRecord.n == body.n))
    if f is None:
        raise HTTPException(404, f"trial {body.trial_id} has no frame {body.n}")
    dup = await s.scalar(
        select(Image.id).where(Image.label_set_id == set_id, Image.trial_id == body.trial_id, Image.frame_n == body.n)
    )
    if dup is not None:
        raise HTTPException(409, f"trial {body.trial_id} frame {body.n} is already image {dup} of this set")
    img = await _frame_image(s, request, ls, f)
    s.add(img)
    await s.commit()
    return _with_etag(await _image_out(s, img), img, 201)


# ---------------------------------------------------------------------------------------------------- images
@router.get("/images/{image_id}", response_model=ImageOut, summary="An image's document, suggestion and version")
async def get_image(image_id: IdPath, p: Viewer, s: Db) -> JSONResponse:
    img = await _get_image(s, image_id)
    return _with_etag(await _image_out(s, img), img)


@router.get("/images/{image_id}/image.png", response_class=Response, responses={200: {"content": {"image/png": {}}}})
async def image_file(image_id: IdPath, request: Request, p: Viewer, s: Db) -> Response:
    img = await _get_image(s, image_id)
    path = services(request).settings.data_dir / img.path
    if not path.is_file():
        raise HTTPException(410, f"image {image_id}'s file is no longer on disk")
    return FileResponse(path, media_type="image/png")


@router.put(
    "/images/{image_id}/annotation",
    response_model=ImageOut,
    summary="Save the image's labelling document (If-Match: its version)",
    responses={412: {"description": "stale version: the body holds the current image"}, 428: {}},
)
async def put_annotation(
    image_id: IdPath,
    p: Labeler,
    s: Db,
    doc: Annotated[dict[str, Any], Body(description="the labelling document (docs/labelling.md)")],
    if_match: Annotated[str | None, Header()] = None,
) -> JSONResponse:
    img = await _get_image(s, image_id)
    if if_match is None:
        raise HTTPException(428, 'If-Match: send the version you edited, as the ETag gave it ("3")')
    if not _matches(img, if_match):
        return await _stale(s, img, if_match)
    now = utcnow()
    if leased_to_other(img, p.id, now):
        holder = (await _names(s, {img.leased_by})).get(img.leased_by or 0, "another labeller")
        raise HTTPException(409, f"image {image_id} is leased to {holder} until {img.lease_until:%H:%M:%S} UTC")
    try:
        checked = validate_annotation(doc, img.width, img.height)
    except ValidationError as e:
        raise _invalid(e) from None
    img.annotation = checked.to_doc()
    img.status = ImageStatus.LABELLED
    img.labelled_by, img.reviewed_by = p.id, None
    img.leased_by, img.lease_until = None, None
    img.version += 1
    try:
        await s.commit()
    except StaleDataError:  # another save of the same version committed first
        await s.rollback()
        return await _stale(s, await _fresh_image(s, image_id), if_match)
    return _with_etag(await _image_out(s, img), img)


@router.post("/images/{image_id}/review", response_model=ImageOut, summary="Mark a labelled image reviewed")
async def review_image(
    image_id: IdPath,
    p: Operator,
    s: Db,
    if_match: Annotated[str | None, Header(description="the version reviewed (optional; the page sends it)")] = None,
) -> JSONResponse:
    img = await _get_image(s, image_id)
    if if_match is not None and not _matches(img, if_match):
        return await _stale(s, img, if_match)
    if img.annotation is None:
        raise HTTPException(409, f"image {image_id} has no annotation to review")
    if img.status == ImageStatus.REVIEWED:
        return _with_etag(await _image_out(s, img), img)  # already reviewed: nothing changes
    img.status, img.reviewed_by = ImageStatus.REVIEWED, p.id
    img.version += 1
    await _commit_or_409(s, f"review of image {image_id}")
    return _with_etag(await _image_out(s, img), img)


# ----------------------------------------------------------------------------------------- export and import
async def _labelled(s: AsyncSession, set_id: int) -> list[label_formats.LabelledImage]:
    rows = (await s.scalars(select(Image).where(Image.label_set_id == set_id).order_by(Image.id))).all()
    return [
        label_formats.LabelledImage(
            r.id,
            r.width,
            r.height,
            r.annotation,
            r.suggestion,
            {
                "status": r.status.value,
                "trial_id": r.trial_id,
                "frame_n": r.frame_n,
                "suggestion_source": r.suggestion_source.value if r.suggestion_source else None,
            },
        )
        for r in rows
    ]


@router.get("/label-sets/{set_id}/export", summary="The set as COCO or Label Studio JSON")
async def export_set(
    set_id: IdPath,
    p: Viewer,
    s: Db,
    format: Annotated[str, Query(description="coco | labelstudio")] = "coco",
    suggestions: bool = False,
) -> JSONResponse:
    ls = await _get_set(s, set_id)
    if format not in label_formats.FORMATS:
        raise HTTPException(422, f"format: unknown format {format!r}; choose from {', '.join(label_formats.FORMATS)}")
    images = await _labelled(s, set_id)
    data: Any
    if format == "coco":
        data = label_formats.to_coco(ls.name, images, suggestions)
    else:
        data = label_formats.to_labelstudio(images, suggestions)
    name = f"{ls.name}-{format}.json"
    ascii_name = "".join(c if c.isascii() and (c.isalnum() or c in "-_.") else "_" for c in name)
    disposition = f"attachment; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(name)}"
    return JSONResponse(data, headers={"Content-Disposition": disposition})


@router.post("/label-sets/{set_id}/import", response_model=ImportOut, summary="Set labels from COCO or Label Studio")
async def import_set(
    set_id: IdPath,
    p: Labeler,
    s: Db,
    data: Annotated[Any, Body(description="a file this set's export wrote (or one in the same format)")],
    format: Annotated[str, Query(description="coco | labelstudio")] = "coco",
) -> ImportOut:
    await _get_set(s, set_id)
    if format not in label_formats.FORMATS:
        raise HTTPException(422, f"format: unknown format {format!r}; choose from {', '.join(label_formats.FORMATS)}")
    rows = {r.id: r for r in (await s.scalars(select(Image).where(Image.label_set_id == set_id))).all()}
    try:
        if format == "coco":
            parsed = label_formats.from_coco(data)
        else:
            parsed = label_formats.from_labelstudio(data, {i: (r.width, r.height) for i, r in rows.items()})
    except ValueError as e:
        raise HTTPException(422, str(e)) from None
    except ValidationError as e:
        raise _invalid(e) from None
    unknown = sorted(x.image_id for x in parsed if x.image_id not in rows)
    if unknown:
        raise HTTPException(422, f"images: {', '.join(map(str, unknown[:10]))} are not images of label set {set_id}")
    now, n_ann, n_sug = utcnow(), 0, 0
    for x in parsed:
        img = rows[x.image_id]
        try:
            ann = validate_annotation(x.annotation.to_doc(), img.width, img.height) if x.annotation else None
            sug = validate_annotation(x.suggestion.to_doc(), img.width, img.height) if x.suggestion else None
        except ValidationError as e:
            raise _invalid(e, (f"image {img.id}",)) from None
        if ann is not None and leased_to_other(img, p.id, now):
            raise HTTPException(409, f"image {img.id} is leased to another labeller; import again after the lease")
        changed = False
        if ann is not None:
            n_ann += 1
            if ann.to_doc() != img.annotation:  # a changed document needs reviewing again
                img.annotation, img.labelled_by = ann.to_doc(), p.id
                img.status, img.reviewed_by = ImageStatus.LABELLED, None
                changed = True
        if sug is not None:
            n_sug += 1
            if sug.to_doc() != img.suggestion:
                img.suggestion, changed = sug.to_doc(), True
            kind = x.suggestion_source
            if kind is not None and kind in set(SuggestionSource) and kind != img.suggestion_source:
                img.suggestion_source, changed = SuggestionSource(kind), True
        if changed:
            img.version += 1
    await _commit_or_409(s, "import")  # all or nothing: an error above stored none of it
    return ImportOut(
        images=sum(1 for x in parsed if x.annotation or x.suggestion), annotations=n_ann, suggestions=n_sug
    )


@router.post(
    "/label-sets/{set_id}/suggest",
    status_code=202,
    summary="Pre-annotate the set's unlabelled images with the active models (a job; labels are never touched)",
)
async def suggest_set(
    set_id: IdPath,
    request: Request,
    p: Labeler,
    s: Db,
    replace_sim: Annotated[bool, Query(description="also replace the simulator's own ground truth")] = False,
) -> dict[str, Any]:
    svc = services(request)
    await _get_set(s, set_id)
    if replace_sim and not p.role.allows(Role.OPERATOR):
        raise HTTPException(403, "replace_sim replaces the simulator's ground truth (training data): operator or above")
    refs = await model_registry.active_refs(svc.sm, svc.settings.data_dir)
    models = {r.value: ref.to_dict() for r, ref in refs.items()}
    if not ({"endpoints", "knots"} & set(models)):
        raise HTTPException(409, "no active endpoints or knots model to suggest with: train one and activate it")
    job = Job(
        kind=JobKind.SUGGEST,
        params={"label_set_id": set_id, "replace_sim": replace_sim, "models": models},
        max_attempts=svc.settings.sim_max_attempts,
    )
    s.add(job)
    await s.commit()
    if svc.runner is not None:
        svc.runner.wake()
    return {"job_id": job.id, "status": job.status.value, "models": {r: m["label"] for r, m in models.items()}}
