"""A label set as training data, on both databases: people's labels first, the simulator's ground truth where
nobody labelled, never a model's own suggestion; an empty or unlabelled set is refused by name."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
from sqlalchemy import select

from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.db.models import Image, ImageStatus, LabelSet, SuggestionSource
from server.jobs.training_data import label_set_samples
from server.vision.learned.data import DatasetError
from tests.vision.learned.synthetic import sample


async def test_a_label_set_trains_on_labels_then_sim_truth(tmp_path: Path, db_url: str) -> None:
    await upgrade_async(db_url)
    engine = make_engine(db_url)
    sm = make_sessionmaker(engine)
    try:
        async with sm() as s:
            full, empty, unlabelled = LabelSet(name="full"), LabelSet(name="empty"), LabelSet(name="unlabelled")
            s.add_all([full, empty, unlabelled])
            await s.flush()
            docs = []
            for i in range(4):
                smp = sample(i)
                rel = f"label_sets/{full.id}/{i}.png"
                (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(tmp_path / rel), smp.gray)
                docs.append(smp.annotation.to_doc())
                s.add(Image(label_set_id=full.id, path=rel, width=160, height=120, frame_n=i))
            await s.flush()
            rows = list(await s.scalars(select(Image.id).where(Image.label_set_id == full.id).order_by(Image.id)))
            s.add(Image(label_set_id=unlabelled.id, path="x.png", width=160, height=120))
            await s.commit()
        async with sm() as s:
            imgs = [await s.get(Image, i) for i in rows]
            imgs[0].annotation, imgs[0].status = docs[0], ImageStatus.LABELLED
            imgs[0].suggestion, imgs[0].suggestion_source = docs[3], SuggestionSource.SIM  # the label wins
            imgs[1].suggestion, imgs[1].suggestion_source = docs[1], SuggestionSource.SIM
            imgs[2].suggestion, imgs[2].suggestion_source = docs[2], SuggestionSource.MODEL  # never trained on
            await s.commit()
        got = await label_set_samples(sm, tmp_path, full.id)
        assert [g.image_id for g in got] == rows[:2]
        assert [g.annotation.to_doc() for g in got] == docs[:2]
        with pytest.raises(DatasetError, match=r"'empty'.* has no images"):
            await label_set_samples(sm, tmp_path, empty.id)
        with pytest.raises(DatasetError, match="none labelled"):
            await label_set_samples(sm, tmp_path, unlabelled.id)
        with pytest.raises(DatasetError, match="label set 999 does not exist"):
            await label_set_samples(sm, tmp_path, 999)
    finally:
        await engine.dispose()
