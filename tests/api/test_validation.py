"""Bad input is a 4xx whose message names the problem; no request produces a 500."""

from __future__ import annotations

import pytest

from tests.helpers.api import Api
from tests.helpers.db import ONLY_SQLITE

BAD_TRIALS = [
    ({"tier": 3}, "tier"),
    ({"tier": "1"}, "tier"),
    ({"tier": True}, "tier"),
    ({}, "tier"),
    ({"tier": 1, "seed": -1}, "seed"),
    ({"tier": 1, "seed": 2**40}, "seed"),
    ({"tier": 1, "seed": "7"}, "seed"),
    ({"tier": 1, "knot": "bowline"}, "knot"),
    ({"tier": 1, "tightness": "medium"}, "tightness"),
    ({"tier": 2, "position": "side"}, "position"),
    ({"tier": 1, "separation": "far"}, "separation"),
    ({"tier": 0, "knot": "overhand"}, "knot"),
    ({"tier": 1, "policy": "magic"}, "policy"),
    ({"tier": 1, "perception": "psychic"}, "perception"),
    ({"tier": 1, "backend": "mars"}, "backend"),
    ({"tier": 1, "time_cap_s": 0}, "time_cap_s"),
    ({"tier": 1, "time_cap_s": "60"}, "time_cap_s"),  # strict types: no strings or booleans for numbers
    ({"tier": 1, "time_cap_s": True}, "time_cap_s"),
    ({"tier": 1, "policy": 1}, "policy"),
    ({"tier": 1, "colour": "red"}, "colour"),
]


@pytest.mark.parametrize(("body", "field"), BAD_TRIALS)
@ONLY_SQLITE
async def test_bad_trial_is_422_naming_the_field(api: Api, body: dict, field: str) -> None:
    r = await api.client.post("/api/trials", json=body, headers=api.auth("operator"))
    assert r.status_code == 422, r.text
    assert field in r.json()["detail"]


@ONLY_SQLITE
async def test_requests_that_are_not_json_or_too_big(api: Api) -> None:
    c, h = api.client, api.auth("operator")
    r = await c.post("/api/trials", content=b"{not json", headers={**h, "Content-Type": "application/json"})
    assert r.status_code == 422 and "JSON" in r.json()["detail"]
    r = await c.post("/api/trials", json=[1, 2], headers=h)
    assert r.status_code == 422
    r = await c.post("/api/trials", content=b"x" * 2_000_000, headers={**h, "Content-Type": "application/json"})
    assert r.status_code == 413 and "too large" in r.json()["detail"]


async def test_unknown_ids_and_out_of_range_parameters(api: Api) -> None:
    c, h = api.client, api.auth("admin")
    for url in (
        "/api/trials/12345",
        "/api/trials/12345/events",
        "/api/trials/12345/frames",
        "/api/trials/12345/failures",
        "/api/batches/77",
        "/api/trials/12345/frames/0/gray.png",
    ):
        r = await c.get(url, headers=h)
        assert r.status_code == 404, url
        assert "12345" in r.json()["detail"] or "77" in r.json()["detail"]
    for url in (
        "/api/trials/99999999999999999999",
        "/api/trials/0",
        "/api/trials/abc",
        "/api/trials/1.0",  # strict path and query integers: not read as 1
        "/api/trials/+1",
        "/api/trials?limit=5.0",
        "/api/trials?tier=true",
        "/api/trials?limit=0",
        "/api/trials?limit=100000",
        "/api/trials?offset=-1",
        "/api/trials?tier=7",
        "/api/trials?status=exploded",
        "/api/trials/1/frames/0/face.jpg",
        "/api/metrics?backend=moon",
        "/api/trials/1/frames/-1/gray.png",
    ):
        r = await c.get(url, headers=h)
        assert r.status_code == 422, f"{url}: {r.status_code} {r.text}"
    r = await c.get("/api/trials/1/events", headers={**h, "Last-Event-ID": "yesterday"})
    assert r.status_code in (404, 422)
    r = await c.patch("/api/users/999", json={"role": "emperor"}, headers=h)
    assert r.status_code == 422 and "role" in r.json()["detail"]
    r = await c.post("/api/users", json={"username": "a b", "password": "short"}, headers=h)
    assert r.status_code == 422 and "username" in r.json()["detail"] and "password" in r.json()["detail"]
    r = await c.post("/api/tokens", json={"name": "t", "expires_in_days": "3"}, headers=h)
    assert r.status_code == 422 and "expires_in_days" in r.json()["detail"]
    r = await c.post("/api/batches", json={"tiers": [0, 0], "per_tier": 1}, headers=h)
    assert r.status_code == 422 and "tiers" in r.json()["detail"]
    r = await c.post("/api/batches", json={"tiers": [1], "per_tier": 0}, headers=h)
    assert r.status_code == 422 and "per_tier" in r.json()["detail"]


@ONLY_SQLITE
async def test_robot_trial_on_a_simulator_only_service_is_409(api: Api) -> None:
    r = await api.client.post("/api/trials", json={"tier": 1, "backend": "robot"}, headers=api.auth("operator"))
    assert r.status_code == 409 and "--backend robot" in r.json()["detail"]


async def test_event_cursor_and_text_edge_cases(api: Api) -> None:
    c, h = api.client, api.auth("operator")
    tid = (await c.post("/api/trials", json={"tier": 0}, headers=h)).json()["id"]
    for bad in ("1" * 5000, "\u00b2".encode(), "-3", "4294967296"):  # the second: superscript two, as UTF-8
        r = await c.get(f"/api/trials/{tid}/events", headers={**h, "Last-Event-ID": bad})
        assert r.status_code == 422, bad[:10]
    assert (await c.get(f"/api/trials/{tid}/events?after=3000000000", headers=h)).status_code == 422
    assert (await c.get(f"/api/trials/{tid}/events?type=x%00y", headers=h)).status_code == 422
    r = await c.post(f"/api/trials/{tid}/failures", json={"mode": "A", "note": "bad\u0000note"}, headers=h)
    assert r.status_code == 422 and "note" in r.json()["detail"]
    r = await c.post("/api/auth/login", json={"username": "ad\u0000min", "password": "x"})
    assert r.status_code == 422 and "username" in r.json()["detail"]


@ONLY_SQLITE
async def test_chunked_bodies_over_the_limit_are_413(api: Api) -> None:
    async def chunks():
        for _ in range(40):
            yield b"x" * 50_000

    r = await api.client.post(
        "/api/trials", content=chunks(), headers={**api.auth("operator"), "Content-Type": "application/json"}
    )
    assert r.status_code == 413

    async def small():
        yield b'{"tier": 0, '
        yield b'"seed": 1}'

    r = await api.client.post(
        "/api/trials", content=small(), headers={**api.auth("operator"), "Content-Type": "application/json"}
    )
    assert r.status_code == 201, r.text
