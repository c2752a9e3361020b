"""What one client may queue (issue 19, findings 9 and 13): trials per batch, the largest time cap, and queued
jobs per user, each refused with a message naming the limit and its setting."""

from __future__ import annotations

import asyncio

from tests.helpers.api import make_api, running_app
from tests.helpers.db import ONLY_SQLITE


@ONLY_SQLITE
async def test_batch_size_and_time_cap_are_bounded(api) -> None:
    c, h = api.client, api.auth("operator")
    r = await c.post("/api/batches", json={"tiers": [0, 1, 2], "per_tier": 40}, headers=h)  # 120 trials
    assert (
        r.status_code == 422 and "at most 100" in r.json()["detail"] and "SGTM_MAX_BATCH_TRIALS" in r.json()["detail"]
    )
    for url, body in (("/api/trials", {"tier": 0}), ("/api/batches", {"tiers": [0], "per_tier": 1})):
        r = await c.post(url, json={**body, "time_cap_s": 3601}, headers=h)
        assert r.status_code == 422 and "time_cap_s" in r.json()["detail"] and "3600" in r.json()["detail"]
    assert (await c.post("/api/trials", json={"tier": 0, "time_cap_s": 3600}, headers=h)).status_code == 201


async def test_queued_jobs_per_user_are_capped_even_when_requests_race(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False, max_queued_jobs_per_user=5) as (app, client):
        api = await make_api(app, client)
        c, op, admin = api.client, api.auth("operator"), api.auth("admin")
        r = await c.post("/api/batches", json={"tiers": [0], "per_tier": 3}, headers=op)
        assert r.status_code == 201
        codes = sorted(
            r.status_code
            for r in await asyncio.gather(*(c.post("/api/trials", json={"tier": 0}, headers=op) for _ in range(6)))
        )
        assert codes == [201, 201, 429, 429, 429, 429], codes  # 3 + 2 = the cap of 5, however they interleave
        r = await c.post("/api/trials", json={"tier": 0}, headers=op)
        assert r.status_code == 429 and "limit is 5" in r.json()["detail"]
        r = await c.post("/api/batches", json={"tiers": [0], "per_tier": 1}, headers=op)
        assert r.status_code == 429
        assert (await c.post("/api/trials", json={"tier": 0}, headers=admin)).status_code == 201  # per user
