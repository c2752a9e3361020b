"""Training runs as persisted jobs, end to end in the runner's worker process: progress stored per step and epoch,
the model registered on success, a cancel that keeps the checkpoint and a resume that continues from it, and a
set with nothing to learn refused with 422."""

from __future__ import annotations

import asyncio
from pathlib import Path

from sqlalchemy import select

from tests.helpers.api import make_api, running_app
from tests.helpers.db import ONLY_SQLITE
from tests.helpers.label_sets import synthetic_label_set


async def _label_set(app, n: int, name: str = "synthetic", labelled: bool = True) -> int:
    svc = app.state.services
    return await synthetic_label_set(svc.sm, svc.settings.data_dir, n, name, labelled)


async def _until(client, url: str, headers: dict, done, what: str, timeout_s: float = 600.0) -> dict:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s  # a hang guard, not a speed target
    while not done(run := (await client.get(url, headers=headers)).json()):
        assert loop.time() < end, f"{what}: {run}"
        await asyncio.sleep(0.3)
    return run


@ONLY_SQLITE
async def test_a_training_run_trains_registers_cancels_and_resumes(tmp_path: Path, db_url: str) -> None:
    async with running_app(tmp_path / "data", db_url, workers=1, heartbeat_s=0.5) as (app, client):
        api = await make_api(app, client)
        op, viewer = api.auth("operator"), api.auth("viewer")
        set_id = await _label_set(app, 12)
        empty = await _label_set(app, 3, name="unlabelled", labelled=False)
        r = await client.post("/api/training-runs", json={"role": "knots", "label_set_id": empty}, headers=op)
        assert r.status_code == 422 and "has no labelled images" in r.json()["detail"]
        r = await client.post("/api/training-runs", json={"role": "knots", "label_set_id": 999}, headers=op)
        assert r.status_code == 422 and "does not exist" in r.json()["detail"]
        r = await client.post(
            "/api/training-runs", json={"role": "knots", "label_set_id": set_id, "arch": "fcn_resnet50"}, headers=op
        )
        assert r.status_code == 422 and "cannot detect knots" in r.text

        body = {"role": "knots", "label_set_id": set_id, "epochs": 2, "batch_size": 4, "threads": 1}
        r = await client.post("/api/training-runs", json=body, headers=op)
        assert r.status_code == 201, r.text
        url = f"/api/training-runs/{r.json()['id']}"
        run = await _until(client, url, viewer, lambda x: x["status"] in ("succeeded", "failed"), "training")
        assert run["status"] == "succeeded", run
        assert [h["epoch"] for h in run["history"]] == [1, 2] and run["progress"]["step"] == run["progress"][
            "total_steps"
        ]
        assert run["history"][-1]["val"]["ap50"] is not None and len(run["dataset_hash"]) == 64
        model = (await client.get(f"/api/models/{run['model_id']}", headers=viewer)).json()
        assert model["role"] == "knots" and model["training_run_id"] == run["id"] and model["source"] == "trained"
        assert model["dataset_hash"] == run["dataset_hash"] and model["meta"]["seed"] == 0

        long = {**body, "epochs": 400}
        r = await client.post("/api/training-runs", json=long, headers=op)
        url = f"/api/training-runs/{r.json()['id']}"
        await _until(client, url, viewer, lambda x: (x["progress"].get("step") or 0) >= 3, "a few steps")
        assert (await client.post(f"{url}/cancel", headers=op)).status_code == 200
        run = await _until(client, url, viewer, lambda x: x["status"] == "cancelled", "cancel")
        stopped_at = run["progress"]["step"]
        assert (await client.post(f"{url}/cancel", headers=op)).status_code == 409
        r = await client.post(f"{url}/resume", headers=op)
        assert r.status_code == 200 and r.json()["status"] == "queued"
        await _until(client, url, viewer, lambda x: x["progress"].get("resumed_from_step") is not None, "resume")
        run = (await client.get(url, headers=viewer)).json()
        assert run["progress"]["resumed_from_step"] >= stopped_at - 1 >= 2
        await client.post(f"{url}/cancel", headers=op)
        await _until(client, url, viewer, lambda x: x["status"] == "cancelled", "second cancel")


@ONLY_SQLITE
async def test_the_active_models_suggest_for_unlabelled_images_only(tmp_path: Path, db_url: str) -> None:
    from server.db.models import Image, ImageStatus, ModelSource
    from server.jobs import model_registry as reg
    from server.vision.annotation import validate_annotation
    from server.vision.learned.config import Role
    from tests.helpers.models import untrained_model

    async with running_app(tmp_path / "data", db_url, workers=1, heartbeat_s=0.5) as (app, client):
        api = await make_api(app, client)
        lab = api.auth("labeler")
        svc = app.state.services
        set_id = await _label_set(app, 4, labelled=False)
        r = await client.post(f"/api/label-sets/{set_id}/suggest", headers=lab)
        assert r.status_code == 409 and "no active endpoints or knots model" in r.json()["detail"]
        for role in Role:
            untrained_model(tmp_path / f"{role.value}.pt", role)
            entry = await reg.register(
                svc.sm, svc.settings.data_dir, tmp_path / f"{role.value}.pt", ModelSource.TRAINED
            )
            await reg.activate(svc.sm, svc.settings.data_dir, entry.id)
        async with svc.sm() as s:
            first = await s.scalar(select(Image.id).where(Image.label_set_id == set_id).order_by(Image.id))
            img = await s.get(Image, first)
            img.annotation, img.status, img.version = {"endpoints": [{"x": 5.0, "y": 5.0}]}, ImageStatus.LABELLED, 2
            await s.commit()
        r = await client.post(f"/api/label-sets/{set_id}/suggest", headers=lab)
        assert r.status_code == 202 and set(r.json()["models"]) == {"endpoints", "knots", "pullpoints"}, r.text

        async def sources() -> list:
            async with svc.sm() as s:
                rows = await s.scalars(select(Image).where(Image.label_set_id == set_id))
                return [(i.id, i.suggestion_source, i.suggestion, i.annotation) for i in rows]

        loop = asyncio.get_running_loop()
        end = loop.time() + 600  # a hang guard
        while sum(1 for _, src, _, _ in await sources() if src == "model") < 3:
            assert loop.time() < end, await sources()
            await asyncio.sleep(0.3)
        for image_id, src, sug, ann in await sources():
            if image_id == first:
                assert src is None and ann == {"endpoints": [{"x": 5.0, "y": 5.0}]}  # a person's labels win
            else:
                assert src == "model"
                validate_annotation(sug, 160, 120)
