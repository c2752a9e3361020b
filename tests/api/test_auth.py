"""Accounts: cookie sessions with CSRF protection, bearer tokens (hashed, revocable), throttled logins, the
first admin."""

from __future__ import annotations

import asyncio

import httpx
from sqlalchemy import select

from server.db.models import ApiToken, User, UserSession
from tests.helpers.api import ADMIN_PASSWORD, Api, running_app
from tests.helpers.db import ONLY_SQLITE


async def test_login_session_me_and_logout(api: Api) -> None:
    c, csrf = await api.session("operator", "operator-password")
    me = (await c.get("/api/me")).json()
    assert me["username"] == "operator" and me["role"] == "operator" and me["auth"] == "session"
    cookies = [
        v.lower()
        for k, v in (
            await httpx.AsyncClient(transport=api.client._transport, base_url="http://testserver").post(
                "/api/auth/login", json={"username": "operator", "password": "operator-password"}
            )
        ).headers.multi_items()
        if k == "set-cookie"
    ]
    assert any(c_.startswith("sgtm_session=") and "httponly" in c_ and "samesite=lax" in c_ for c_ in cookies)
    r = await c.post("/api/auth/logout", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 204
    assert (await c.get("/api/me")).status_code == 401
    await c.aclose()


async def test_cookie_writes_need_the_csrf_header(api: Api) -> None:
    c, csrf = await api.session("operator", "operator-password")
    r = await c.post("/api/trials", json={"tier": 0})
    assert r.status_code == 403 and "CSRF" in r.json()["detail"]
    r = await c.post("/api/trials", json={"tier": 0}, headers={"X-CSRF-Token": "wrong"})
    assert r.status_code == 403
    r = await c.post("/api/trials", json={"tier": 0}, headers={"X-CSRF-Token": csrf})
    assert r.status_code == 201
    assert (await c.get("/api/trials")).status_code == 200  # reads need no header
    await c.aclose()


async def test_tokens_are_hashed_usable_and_revocable(api: Api) -> None:
    c = api.client
    h = api.auth("viewer")
    assert (await c.get("/api/me", headers=h)).json()["auth"] == "token"
    made = await c.post("/api/tokens", json={"name": "script"}, headers=h)
    assert made.status_code == 201
    raw, tid = made.json()["token"], made.json()["id"]
    async with api.app.state.services.sm() as s:
        stored = (await s.scalars(select(ApiToken))).all()
        assert all(raw not in (t.token_hash, t.prefix + "x") and len(t.token_hash) == 64 for t in stored)
        users = (await s.scalars(select(User))).all()
        assert all(u.password_hash.startswith("scrypt$") for u in users)
        assert all(len(x.token_hash) == 64 for x in (await s.scalars(select(UserSession))).all())
    bh = {"Authorization": f"Bearer {raw}"}
    assert (await c.get("/api/trials", headers=bh)).status_code == 200
    listed = (await c.get("/api/tokens", headers=h)).json()
    assert {t["name"] for t in listed} == {"viewer", "script"} and all("token" not in t for t in listed)
    # someone else's token is invisible to a non-admin
    assert (await c.delete(f"/api/tokens/{tid}", headers=api.auth("operator"))).status_code == 404
    assert (await c.delete(f"/api/tokens/{tid}", headers=h)).status_code == 204
    r = await c.get("/api/trials", headers=bh)
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    assert (await c.get("/api/trials", headers={"Authorization": "Bearer nonsense"})).status_code == 401


async def test_token_cannot_exceed_its_owners_role(api: Api) -> None:
    r = await api.client.post("/api/tokens", json={"name": "x", "role": "admin"}, headers=api.auth("operator"))
    assert r.status_code == 403
    r = await api.client.post("/api/tokens", json={"name": "ro", "role": "viewer"}, headers=api.auth("operator"))
    ro = {"Authorization": f"Bearer {r.json()['token']}"}
    assert (await api.client.post("/api/trials", json={"tier": 0}, headers=ro)).status_code == 403


async def test_disabled_user_loses_access(api: Api) -> None:
    c = api.client
    assert (
        await c.patch(f"/api/users/{api.user_ids['viewer']}", json={"active": False}, headers=api.auth("admin"))
    ).status_code == 200
    assert (await c.get("/api/trials", headers=api.auth("viewer"))).status_code == 401


async def test_last_admin_cannot_be_demoted(api: Api) -> None:
    r = await api.client.patch(
        f"/api/users/{api.user_ids['admin']}", json={"role": "viewer"}, headers=api.auth("admin")
    )
    assert r.status_code == 409 and "last active admin" in r.json()["detail"]


async def test_two_admins_demoting_each_other_at_once_leave_one_admin(api: Api) -> None:
    c, admin = api.client, api.auth("admin")
    other = await c.post(
        "/api/users", json={"username": "admin2", "password": "admin2-password", "role": "admin"}, headers=admin
    )
    assert other.status_code == 201, other.text
    s2, csrf2 = await api.session("admin2", "admin2-password")
    first, second = api.user_ids["admin"], other.json()["id"]
    for _ in range(4):  # each round races the two demotions; the database must let exactly one through
        a, b = await asyncio.gather(
            c.patch(f"/api/users/{second}", json={"role": "viewer"}, headers=admin),
            s2.patch(f"/api/users/{first}", json={"role": "viewer"}, headers={"X-CSRF-Token": csrf2}),
        )
        assert sorted((a.status_code, b.status_code)) in ([200, 403], [200, 409]), (a.text, b.text)
        if a.status_code == 200:  # the first admin demoted the second: it is the survivor
            survivor, headers, loser = c, admin, second
        else:
            survivor, headers, loser = s2, {"X-CSRF-Token": csrf2}, first
        users = (await survivor.get("/api/users", headers=headers)).json()
        assert sum(u["role"] == "admin" and u["active"] for u in users) == 1
        r = await survivor.patch(f"/api/users/{loser}", json={"role": "admin"}, headers=headers)  # the next round
        assert r.status_code == 200, r.text
    await s2.aclose()


@ONLY_SQLITE
async def test_failed_logins_are_rate_limited(api: Api) -> None:
    c = httpx.AsyncClient(transport=api.client._transport, base_url="http://testserver")
    codes = [
        (await c.post("/api/auth/login", json={"username": "viewer", "password": "wrong"})).status_code
        for _ in range(7)
    ]
    assert codes[:5] == [401] * 5 and codes[5:] == [429, 429]
    r = await c.post("/api/auth/login", json={"username": "viewer", "password": "viewer-password"})
    assert r.status_code == 429 and int(r.headers["retry-after"]) > 0  # even the right password waits
    # another user is not locked out by this one's failures
    assert (
        await c.post("/api/auth/login", json={"username": "operator", "password": "operator-password"})
    ).status_code == 200
    await c.aclose()


@ONLY_SQLITE
async def test_first_start_creates_admin_with_a_random_password_printed_once(tmp_path, db_url) -> None:
    from asgi_lifespan import LifespanManager

    from server.app import create_app
    from server.config import Settings

    said: list[str] = []
    # the shipped models' import is announced too; it has a test of its own
    settings = Settings(data_dir=tmp_path / "d", database_url=db_url, run_jobs=False, shipped_models=False)
    app = create_app(settings, announce=said.append)
    async with LifespanManager(app) as mgr:
        pw = said[0].split("password ")[1].split(" ")[0]
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=mgr.app), base_url="http://t") as c:
            assert (await c.post("/api/auth/login", json={"username": "admin", "password": pw})).status_code == 200
    async with LifespanManager(create_app(settings, announce=said.append)):
        assert len(said) == 2  # the second start announces the reset command, not a password
    assert len(said) == 2 and pw not in said[1] and "set-password" in said[1]  # never printed again


@ONLY_SQLITE
async def test_health_needs_no_auth_and_tells_strangers_only_ok(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False) as (_app, c):
        r = await c.get("/api/health")
        assert r.status_code == 200 and r.json() == {"status": "ok"}  # no worker id, queue or hardware
        assert (await c.get("/api/me")).status_code == 401
        await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        body = (await c.get("/api/health")).json()
        assert body["database"]["ok"] and body["runner"]["enabled"] is False  # a web-only process is healthy


async def test_a_down_scoped_token_cannot_mint_a_stronger_one(api: Api) -> None:
    c = api.client
    r = await c.post("/api/tokens", json={"name": "script", "role": "viewer"}, headers=api.auth("admin"))
    weak = {"Authorization": f"Bearer {r.json()['token']}"}
    assert (await c.post("/api/tokens", json={"name": "x", "role": "admin"}, headers=weak)).status_code == 403
    child = await c.post("/api/tokens", json={"name": "child"}, headers=weak)  # no role: the token's, not admin
    assert child.status_code == 201 and child.json()["role"] == "viewer"
    ch = {"Authorization": f"Bearer {child.json()['token']}"}
    assert (await c.get("/api/users", headers=ch)).status_code == 403


@ONLY_SQLITE
async def test_parallel_guesses_do_not_pass_the_throttle(api: Api) -> None:
    import asyncio

    c = httpx.AsyncClient(transport=api.client._transport, base_url="http://testserver")
    rs = await asyncio.gather(
        *(c.post("/api/auth/login", json={"username": "admin", "password": f"guess{i}"}) for i in range(12))
    )
    codes = sorted(r.status_code for r in rs)
    assert codes.count(401) == 5 and codes.count(429) == 7
    await c.aclose()


async def test_a_new_password_ends_open_sessions(api: Api) -> None:
    c2, _csrf = await api.session("viewer", "viewer-password")
    assert (await c2.get("/api/me")).status_code == 200
    r = await api.client.patch(
        f"/api/users/{api.user_ids['viewer']}", json={"password": "brand-new-password"}, headers=api.auth("admin")
    )
    assert r.status_code == 200
    assert (await c2.get("/api/me")).status_code == 401
    await c2.aclose()
    assert (await api.client.get("/api/me", headers=api.auth("viewer"))).status_code == 200  # tokens stay


@ONLY_SQLITE
async def test_duplicate_username_is_409(api: Api) -> None:
    r = await api.client.post(
        "/api/users", json={"username": "viewer", "password": "password123"}, headers=api.auth("admin")
    )
    assert r.status_code == 409


@ONLY_SQLITE
async def test_usernames_are_unique_without_regard_to_case_or_unicode_spelling(api: Api) -> None:
    c, h = api.client, api.auth("admin")
    for name in ("Admin", "ADMIN", "Ａｄｍｉｎ", " admin "):
        r = await c.post("/api/users", json={"username": name, "password": "password123"}, headers=h)
        assert r.status_code == 409 and "taken" in r.json()["detail"], (name, r.text)
    for name in (".", "..", "-_-", "...", "a b", "ädmin", ""):
        r = await c.post("/api/users", json={"username": name, "password": "password123"}, headers=h)
        assert r.status_code == 422 and "username" in r.json()["detail"], (name, r.text)
    r = await c.post("/api/users", json={"username": "Ｌａｂ-2", "password": "password123"}, headers=h)
    assert r.status_code == 201 and r.json()["username"] == "Lab-2"  # stored NFKC-normalised
    r = await c.post("/api/auth/login", json={"username": "lab-2", "password": "password123"})
    assert r.status_code == 200  # and found in any case


async def test_disabling_a_user_revokes_sessions_and_tokens_for_good(api: Api) -> None:
    c, admin = api.client, api.auth("admin")
    session, _csrf = await api.session("operator", "operator-password")
    token = api.auth("operator")
    assert (await session.get("/api/me")).status_code == 200
    uid = api.user_ids["operator"]
    assert (await c.patch(f"/api/users/{uid}", json={"active": False}, headers=admin)).status_code == 200
    assert (await c.patch(f"/api/users/{uid}", json={"active": True}, headers=admin)).status_code == 200
    assert (await session.get("/api/me")).status_code == 401  # enabling again does not bring them back
    assert (await c.get("/api/me", headers=token)).status_code == 401
    await session.aclose()
    fresh, _ = await api.session("operator", "operator-password")  # a new login works
    assert (await fresh.get("/api/me")).status_code == 200
    await fresh.aclose()
