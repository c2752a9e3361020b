"""Forwarded headers are believed only from configured proxies (SGTM_TRUSTED_PROXIES): they feed the throttle,
the access log and, with X-Forwarded-Proto, the cookies' Secure flag (issue 19, finding 2)."""

from __future__ import annotations

import httpx
import pytest
from pydantic import ValidationError

from server.config import Settings
from tests.helpers.api import ADMIN_PASSWORD, running_app
from tests.helpers.db import ONLY_SQLITE


def _from(app, addr: str) -> httpx.AsyncClient:
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app, client=(addr, 40000)), base_url="http://t")


async def _guesses(c: httpx.AsyncClient, n: int, forwarded_for=lambda i: f"203.0.113.{i}") -> list[int]:
    return [
        (
            await c.post(
                "/api/auth/login",
                json={"username": "admin", "password": "guess"},
                headers={"X-Forwarded-For": forwarded_for(i)},
            )
        ).status_code
        for i in range(n)
    ]


@ONLY_SQLITE
async def test_forwarded_for_from_an_untrusted_client_is_ignored(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False) as (app, _c):
        c = _from(app, "10.0.0.66")
        # a new forged address on every guess does not reset the backoff: the real address counts
        assert await _guesses(c, 7) == [401] * 5 + [429, 429]
        r = await c.post(
            "/api/auth/login",
            json={"username": "admin", "password": ADMIN_PASSWORD},
            headers={"X-Forwarded-Proto": "https"},
        )
        assert r.status_code == 429
        await c.aclose()


@ONLY_SQLITE
async def test_a_trusted_proxy_names_the_client_and_the_scheme(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False, trusted_proxies="10.0.0.2, 192.168.7.0/24") as (
        app,
        _c,
    ):
        proxy = _from(app, "192.168.7.9")
        assert await _guesses(proxy, 7, lambda i: "198.51.100.5") == [401] * 5 + [429, 429]
        # another client behind the same proxy is another address
        r = await proxy.post(
            "/api/auth/login",
            json={"username": "admin", "password": ADMIN_PASSWORD},
            headers={"X-Forwarded-For": "198.51.100.6", "X-Forwarded-Proto": "https"},
        )
        assert r.status_code == 200
        cookies = [v.lower() for k, v in r.headers.multi_items() if k == "set-cookie"]
        assert cookies and all("secure" in v for v in cookies)  # https at the proxy: Secure cookies
        await proxy.aclose()


@ONLY_SQLITE
async def test_cookie_secure_sets_the_flag_without_a_proxy(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False, cookie_secure=True) as (_app, c):
        r = await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        assert all("secure" in v.lower() for k, v in r.headers.multi_items() if k == "set-cookie")
    async with running_app(tmp_path / "e", db_url, run_jobs=False) as (_app, c):
        r = await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        assert not any("secure" in v.lower() for k, v in r.headers.multi_items() if k == "set-cookie")


def test_a_bad_proxy_entry_is_named() -> None:
    with pytest.raises(ValidationError, match="not-an-ip"):
        Settings(trusted_proxies="10.0.0.2,not-an-ip")
