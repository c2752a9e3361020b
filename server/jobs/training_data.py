"""A label set as training data: each image with what a person labelled on it, or, where nobody has, the
simulator's ground truth (a model's own suggestions are never trained on)."""

from __future__ import annotations

from pathlib import Path

import cv2
from sqlalchemy import select
from sqlalchemy.ext.asyncio import async_sessionmaker

from server.db.models import Image, LabelSet, SuggestionSource
from server.vision.annotation import validate_annotation
from server.vision.learned.data import DatasetError, Sample


async def label_set_samples(sm: async_sessionmaker, data_dir: Path, set_id: int) -> list[Sample]:
    """The usable labelled images of label set ``set_id``; a DatasetError says why there are none."""
    async with sm() as s:
        ls = await s.get(LabelSet, set_id)
        if ls is None:
            raise DatasetError(f"label set {set_id} does not exist")
        rows = list(await s.scalars(select(Image).where(Image.label_set_id == set_id).order_by(Image.id)))
    if not rows:
        raise DatasetError(f"label set {set_id} ({ls.name!r}) has no images")
    out: list[Sample] = []
    for img in rows:
        doc = img.annotation
        if doc is None and img.suggestion_source is SuggestionSource.SIM:
            doc = img.suggestion
        if doc is None:
            continue
        try:
            ann = validate_annotation(doc, img.width, img.height)
        except ValueError as e:  # pydantic's ValidationError is one
            raise DatasetError(f"label set {set_id}: image {img.id}'s document does not validate: {e}") from e
        if ann.unusable:
            continue
        path = Path(data_dir) / img.path
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise DatasetError(f"label set {set_id}: image {img.id}'s file {path} is missing or unreadable")
        out.append(Sample(img.id, gray, ann))
    if not out:
        raise DatasetError(
            f"label set {set_id} ({ls.name!r}) has {len(rows)} images but none labelled, and no simulator ground truth"
        )
    return out
