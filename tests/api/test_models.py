"""The model registry through the API on both databases: list and activate (operator and up), a corrupt file
refused with 409 while the previous model stays, and learned-perception trials launched with the active models
(refused by name while a role has none)."""

from __future__ import annotations

import json
from pathlib import Path

from server.db.models import ModelSource
from server.jobs import model_registry as reg
from server.vision.learned.config import Role
from tests.helpers.api import Api, running_app
from tests.helpers.db import ONLY_SQLITE
from tests.helpers.models import untrained_model


async def _register(api: Api, tmp_path: Path, role: Role, seed: int = 0) -> int:
    svc = api.app.state.services  # type: ignore[attr-defined]
    untrained_model(tmp_path / f"{role.value}-{seed}.pt", role, seed=seed)
    entry = await reg.register(svc.sm, svc.settings.data_dir, tmp_path / f"{role.value}-{seed}.pt", ModelSource.TRAINED)
    return entry.id


async def test_list_activate_and_launch_learned_trials(api: Api, tmp_path: Path) -> None:
    c, op, viewer = api.client, api.auth("operator"), api.auth("viewer")
    r = await c.post("/api/trials", json={"tier": 1, "perception": "learned"}, headers=op)
    assert r.status_code == 409 and "no active endpoints or knots or pullpoints model" in r.json()["detail"]
    ids = {role: await _register(api, tmp_path, role) for role in Role}
    spare = await _register(api, tmp_path, Role.KNOTS, seed=5)
    listed = (await c.get("/api/models", headers=viewer)).json()
    assert [m["id"] for m in listed] == sorted([*ids.values(), spare], reverse=True)
    assert not any(m["active"] for m in listed) and listed[0]["metrics"] == {"note": "untrained"}
    assert [m["id"] for m in (await c.get("/api/models?role=knots", headers=viewer)).json()] == [spare, ids[Role.KNOTS]]
    assert (await c.get("/api/models?role=ropes", headers=viewer)).status_code == 422
    assert (await c.post(f"/api/models/{spare}/activate", headers=viewer)).status_code == 403
    for mid in ids.values():
        r = await c.post(f"/api/models/{mid}/activate", headers=op)
        assert r.status_code == 200 and r.json()["active"], r.text
    assert (await c.get(f"/api/models/{ids[Role.KNOTS]}", headers=viewer)).json()["active"]
    assert (await c.post("/api/models/999/activate", headers=op)).status_code == 404

    r = await c.post("/api/trials", json={"tier": 1, "seed": 3, "perception": "learned"}, headers=op)
    assert r.status_code == 201, r.text
    job_spec = await _job_spec(api, r.json()["id"])
    launched = job_spec["perception_models"]
    assert {k: v["label"] for k, v in launched.items()} == {role.value: f"model:{i}" for role, i in ids.items()}

    # switching the knots model changes what the next trial gets, not what the queued one got
    await c.post(f"/api/models/{spare}/activate", headers=op)
    r2 = await c.post("/api/trials", json={"tier": 1, "seed": 4, "perception": "learned"}, headers=op)
    assert (await _job_spec(api, r2.json()["id"]))["perception_models"]["knots"]["label"] == f"model:{spare}"
    assert (await _job_spec(api, r.json()["id"]))["perception_models"]["knots"]["label"] == f"model:{ids[Role.KNOTS]}"
    classical = (await c.post("/api/trials", json={"tier": 1, "seed": 4}, headers=op)).json()
    assert "perception_models" not in await _job_spec(api, classical["id"])


async def test_a_corrupt_model_is_refused_and_the_previous_stays_active(api: Api, tmp_path: Path) -> None:
    c, op = api.client, api.auth("operator")
    a, b = await _register(api, tmp_path, Role.ENDPOINTS, 1), await _register(api, tmp_path, Role.ENDPOINTS, 2)
    assert (await c.post(f"/api/models/{a}/activate", headers=op)).status_code == 200
    svc = api.app.state.services  # type: ignore[attr-defined]
    path = svc.settings.data_dir / (await reg.get(svc.sm, b)).path
    path.write_bytes(path.read_bytes()[:-10])
    r = await c.post(f"/api/models/{b}/activate", headers=op)
    assert r.status_code == 409 and "does not match the expected" in r.json()["detail"]
    assert [m["id"] for m in (await c.get("/api/models", headers=op)).json() if m["active"]] == [a]


@ONLY_SQLITE
async def test_the_shipped_models_enter_the_registry_on_first_start(tmp_path: Path, db_url: str, monkeypatch) -> None:
    from server.vision.learned import shipped

    folder = tmp_path / "shipped"
    folder.mkdir()
    sha = untrained_model(folder / "knots.pt", Role.KNOTS)
    (folder / "manifest.json").write_text(
        json.dumps({"models": [{"role": "knots", "file": "knots.pt", "sha256": sha}]})
    )
    monkeypatch.setattr(shipped, "SHIPPED_DIR", folder)
    monkeypatch.setattr(reg, "SHIPPED_DIR", folder)
    for _ in range(2):  # the second start finds it registered
        async with running_app(tmp_path / "data", db_url, run_jobs=False, shipped_models=True) as (app, _client):
            svc = app.state.services  # type: ignore[attr-defined]
            models = await reg.list_models(svc.sm)
            assert [(m.role, m.source.value, m.active, m.sha256) for m in models] == [("knots", "shipped", True, sha)]


async def _job_spec(api: Api, trial_id: int) -> dict:
    from sqlalchemy import select

    from server.db.models import Job, Trial

    svc = api.app.state.services  # type: ignore[attr-defined]
    async with svc.sm() as s:
        job = await s.scalar(select(Job).join(Trial, Trial.job_id == Job.id).where(Trial.id == trial_id))
        return dict(job.params["spec"])
