"""The app under httpx's ASGI transport (lifespan included), users of every role, and their credentials."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
from asgi_lifespan import LifespanManager

from server.app import create_app
from server.config import Settings

ADMIN_PASSWORD = "admin-password-1"
ROLES = ("viewer", "labeler", "operator", "admin")


@asynccontextmanager
async def running_app(data_dir: Path, db_url: str, **settings) -> AsyncIterator[tuple[object, httpx.AsyncClient]]:
    robot = settings.pop("robot", None)
    settings.setdefault("shipped_models", False)  # copying the shipped models into every test's registry is slow
    cfg = Settings(data_dir=data_dir, database_url=db_url, admin_password=ADMIN_PASSWORD, **settings)
    app = create_app(cfg, announce=lambda _msg: None, robot=robot)
    async with LifespanManager(app, startup_timeout=60, shutdown_timeout=60) as mgr:
        transport = httpx.ASGITransport(app=mgr.app)
        async with httpx.AsyncClient(transport=transport, base_url="http://testserver") as client:
            yield app, client


@dataclass
class Api:
    app: object
    client: httpx.AsyncClient
    tokens: dict[str, str]  # role -> bearer token
    user_ids: dict[str, int]

    def auth(self, role: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[role]}"}

    async def session(self, username: str, password: str) -> tuple[httpx.AsyncClient, str]:
        """A separate cookie client logged in as ``username``; returns it and its CSRF token."""
        c = httpx.AsyncClient(transport=self.client._transport, base_url="http://testserver")
        r = await c.post("/api/auth/login", json={"username": username, "password": password})
        assert r.status_code == 200, r.text
        return c, r.json()["csrf_token"]


async def make_api(app, client: httpx.AsyncClient) -> Api:
    r = await client.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
    assert r.status_code == 200, r.text
    csrf = {"X-CSRF-Token": r.json()["csrf_token"]}
    tokens, ids = {}, {"admin": r.json()["id"]}
    for role in ROLES[:-1]:
        u = await client.post(
            "/api/users", json={"username": role, "password": f"{role}-password", "role": role}, headers=csrf
        )
        assert u.status_code == 201, u.text
        ids[role] = u.json()["id"]
    t = await client.post("/api/tokens", json={"name": "admin"}, headers=csrf)
    tokens["admin"] = t.json()["token"]
    for role in ROLES[:-1]:
        c = httpx.AsyncClient(transport=client._transport, base_url="http://testserver")
        r = await c.post("/api/auth/login", json={"username": role, "password": f"{role}-password"})
        t = await c.post("/api/tokens", json={"name": role}, headers={"X-CSRF-Token": r.json()["csrf_token"]})
        assert t.status_code == 201, t.text
        tokens[role] = t.json()["token"]
        await c.aclose()
    client.cookies.clear()
    return Api(app, client, tokens, ids)
