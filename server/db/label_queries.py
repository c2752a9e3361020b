"""The label-set queries the API and the generation job share: progress counts, pages of images, the next image
to label under a lease, and the trial frames a set is made from."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import case, func, or_, select, update
from sqlalchemy.ext.asyncio import AsyncSession

from server.db.models import FrameRecord, Image, ImageStatus, Job, JobStatus, LabelSet

IMAGE_STATUSES = tuple(s.value for s in ImageStatus)


@dataclass(frozen=True)
class SetCounts:
    total: int = 0
    labelled: int = 0  # labelled or reviewed: an annotation exists
    reviewed: int = 0


def set_status(job: Job | None) -> str:
    """A label set's status, from its generation job: ready, generating, cancelled or failed."""
    if job is None or job.status == JobStatus.SUCCEEDED:
        return "ready"
    if job.status in (JobStatus.QUEUED, JobStatus.RUNNING):
        return "generating"
    return "cancelled" if job.status == JobStatus.CANCELLED else "failed"


async def set_counts(s: AsyncSession, set_ids: Sequence[int]) -> dict[int, SetCounts]:
    """Images per set, and how many are labelled and reviewed."""
    if not set_ids:
        return {}
    rows = await s.execute(
        select(Image.label_set_id, Image.status, func.count())
        .where(Image.label_set_id.in_(set_ids))
        .group_by(Image.label_set_id, Image.status)
    )
    per: dict[int, dict[ImageStatus, int]] = {}
    for set_id, status, n in rows:
        per.setdefault(set_id, {})[ImageStatus(status)] = n
    out = {}
    for i in set_ids:
        c = per.get(i, {})
        reviewed = c.get(ImageStatus.REVIEWED, 0)
        out[i] = SetCounts(sum(c.values()), c.get(ImageStatus.LABELLED, 0) + reviewed, reviewed)
    return out


async def page_of_images(
    s: AsyncSession, set_id: int, status: str | None, limit: int, offset: int
) -> tuple[list[Image], int]:
    """One page of a set's images in order, and how many match in all."""
    q = select(Image).where(Image.label_set_id == set_id)
    if status is not None:
        q = q.where(Image.status == ImageStatus(status))
    total = await s.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = (await s.scalars(q.order_by(Image.id).limit(limit).offset(offset))).all()
    return list(rows), total


def leased_to_other(image: Image, user_id: int, now: datetime) -> bool:
    return image.leased_by not in (None, user_id) and image.lease_until is not None and image.lease_until > now


LEASE_TRIES = 5  # candidates tried when other labellers keep taking them first


async def lease_next(
    s: AsyncSession, set_id: int, user_id: int, now: datetime, lease_s: float, skip: int | None = None
) -> Image | None:
    """Lease the next unlabelled image nobody else holds to ``user_id`` for ``lease_s``, and commit. An image
    this user already holds comes first (a reload resumes it), unless it is ``skip``, whose lease is given back.
    Each lease is one conditional UPDATE, so two labellers asking at once never get the same image."""
    if skip is not None:
        await s.execute(
            update(Image)
            .where(Image.id == skip, Image.label_set_id == set_id, Image.leased_by == user_id)
            .values(leased_by=None, lease_until=None)
            .execution_options(synchronize_session=False)
        )
    free = or_(Image.leased_by.is_(None), Image.leased_by == user_id, Image.lease_until <= now)
    for _ in range(LEASE_TRIES):
        pick = select(Image.id).where(Image.label_set_id == set_id, Image.status == ImageStatus.UNLABELLED, free)
        if skip is not None:
            pick = pick.where(Image.id != skip)
        pick = pick.order_by(case((Image.leased_by == user_id, 0), else_=1), Image.id).limit(1)
        candidate = await s.scalar(pick)
        if candidate is None:
            await s.commit()
            return None
        taken = await s.scalar(
            update(Image)
            .where(Image.id == candidate, Image.status == ImageStatus.UNLABELLED, free)
            .values(leased_by=user_id, lease_until=now + timedelta(seconds=lease_s))
            .returning(Image.id)
            .execution_options(synchronize_session=False)
        )
        await s.commit()
        if taken is not None:
            return await s.get(Image, taken, populate_existing=True)
    return None


async def trial_frames(s: AsyncSession, trial_ids: Sequence[int], every: int) -> list[FrameRecord]:
    """Every ``every``-th stored frame of each trial (its first frame included), in trial then frame order."""
    rows = (
        await s.scalars(
            select(FrameRecord).where(FrameRecord.trial_id.in_(trial_ids)).order_by(FrameRecord.trial_id, FrameRecord.n)
        )
    ).all()
    seen: dict[int, int] = {}
    out = []
    for f in rows:
        k = seen.get(f.trial_id, 0)
        seen[f.trial_id] = k + 1
        if k % every == 0:
            out.append(f)
    return out


async def label_set_by_name(s: AsyncSession, name: str) -> LabelSet | None:
    return await s.scalar(select(LabelSet).where(LabelSet.name == name))
