"""The login throttle slows a guesser per (username, address) with a growing backoff, caps one address's
failures over all names, and never locks the owner out from another address (issue 19, finding 1)."""

from __future__ import annotations

import httpx

from server.api.throttle import LoginThrottle, ThrottlePolicy
from tests.helpers.api import Api
from tests.helpers.db import ONLY_SQLITE


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _fail(th: LoginThrottle, user: str, addr: str) -> float:
    return th.begin(user, addr)  # never followed by succeeded(): a wrong password


def test_the_backoff_doubles_per_failure_up_to_its_cap_and_is_per_address() -> None:
    clock = Clock()
    th = LoginThrottle(ThrottlePolicy(free_failures=5, backoff_base_s=1, backoff_max_s=8, window_s=300), clock)
    for _ in range(5):
        assert _fail(th, "admin", "10.0.0.66") == 0  # the free failures
    waits = []
    for _ in range(6):
        wait = th.begin("admin", "10.0.0.66")
        assert wait > 0  # refused at once: it must wait
        waits.append(wait)
        clock.t += wait
        assert _fail(th, "admin", "10.0.0.66") == 0  # after waiting, one more guess is allowed
    assert waits == [1, 2, 4, 8, 8, 8]  # progressive, capped: never a fixed lock
    assert th.begin("admin", "10.0.0.7") == 0  # the owner elsewhere is not slowed
    th.succeeded("admin", "10.0.0.7")
    assert th.begin("ADMIN", "10.0.0.66") > 0 and th.begin("Ａｄｍｉｎ", "10.0.0.66") > 0  # one name, any spelling
    clock.t += 301
    assert th.begin("admin", "10.0.0.66") == 0  # forgotten after the window


def test_one_address_is_capped_over_all_usernames() -> None:
    clock = Clock()
    th = LoginThrottle(ThrottlePolicy(free_failures=5, address_failures=20, window_s=300), clock)
    for i in range(20):
        assert _fail(th, f"user{i}", "10.0.0.66") == 0  # one guess per name: no pair backoff
        clock.t += 1
    assert 0 < th.begin("someone-else", "10.0.0.66") <= 300
    assert th.begin("someone-else", "10.0.0.7") == 0


def _client(api: Api, addr: str) -> httpx.AsyncClient:
    app = api.client._transport.app  # type: ignore[attr-defined]
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app, client=(addr, 40000)), base_url="http://t")


@ONLY_SQLITE
async def test_an_attacker_cannot_lock_the_admin_out(api: Api) -> None:
    attacker, owner = _client(api, "10.0.0.66"), _client(api, "10.0.0.7")
    for spelling in ("admin", "Admin", "ADMIN", "Ａｄｍｉｎ") * 3:
        r = await attacker.post("/api/auth/login", json={"username": spelling, "password": "guess"})
        assert r.status_code in (401, 429)
    assert r.status_code == 429 and 0 < int(r.headers["retry-after"]) <= 61
    r = await owner.post("/api/auth/login", json={"username": "admin", "password": "admin-password-1"})
    assert r.status_code == 200, r.text  # the right password from another address logs in at once
    await attacker.aclose()
    await owner.aclose()


@ONLY_SQLITE
async def test_the_owner_behind_the_same_address_waits_seconds_not_minutes(api: Api) -> None:
    c = _client(api, "10.0.0.8")
    codes = [
        (await c.post("/api/auth/login", json={"username": "viewer", "password": "wrong"})).status_code
        for _ in range(6)
    ]
    assert codes == [401] * 5 + [429]
    r = await c.post("/api/auth/login", json={"username": "viewer", "password": "viewer-password"})
    assert r.status_code == 429 and int(r.headers["retry-after"]) <= 2  # the first backoff step, not 300 s
    await c.aclose()
