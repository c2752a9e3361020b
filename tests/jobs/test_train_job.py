"""Training runs as persisted jobs, end to end in the runner's worker process: progress stored per step and epoch,
the model registered on success, a cancel that keeps the checkpoint and a resume that continues from it, and a
set with nothing to learn refused with 422."""

from __future__ import annotations

import asyncio
from pathlib import Path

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
