"""Label sets of synthetic frames written straight into a service's database and data directory, for training
tests (generating simulated frames takes minutes; these take milliseconds)."""

from __future__ import annotations

from pathlib import Path

import cv2
from sqlalchemy.ext.asyncio import async_sessionmaker

from server.db.models import Image, LabelSet, SuggestionSource
from tests.vision.learned.synthetic import H, W, sample


async def synthetic_label_set(
    sm: async_sessionmaker, data_dir: Path, n: int, name: str = "synthetic", labelled: bool = True
) -> int:
    """A set of ``n`` synthetic frames whose truth is the simulator-style suggestion (none if not ``labelled``)."""
    async with sm() as s:
        ls = LabelSet(name=name)
        s.add(ls)
        await s.flush()
        for i in range(n):
            smp = sample(i)
            rel = f"label_sets/{ls.id}/{i}.png"
            (data_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(data_dir / rel), smp.gray)
            img = Image(label_set_id=ls.id, path=rel, width=W, height=H, frame_n=i)
            if labelled:
                img.suggestion, img.suggestion_source = smp.annotation.to_doc(), SuggestionSource.SIM
            s.add(img)
        await s.commit()
        return ls.id
