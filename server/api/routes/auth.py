"""Login and logout (cookie sessions with a CSRF token), the current user, and API tokens."""

from __future__ import annotations

import secrets
from datetime import timedelta
from typing import Literal, TypeVar

from fastapi import APIRouter, HTTPException, Request, Response
from sqlalchemy import select, update

from server.api.deps import CSRF_COOKIE, SESSION_COOKIE, Db, IdPath, Viewer, hashing, services
from server.api.schemas import Login, MeOut, TokenCreate, TokenCreated, TokenOut
from server.db.base import utcnow
from server.db.credentials import hash_token, new_token, verify_password
from server.db.models import ApiToken, User, UserSession
from server.db.usernames import named

T = TypeVar("T", bound=TokenOut)

router = APIRouter(tags=["accounts"])

# Verified against when the username is unknown, so both cases take the same time.
_DUMMY_HASH = "scrypt$16384$8$1$AAAAAAAAAAAAAAAAAAAAAA$" + "A" * 43


def _me(user: User, via: Literal["session", "token"], csrf: str | None = None) -> MeOut:
    return MeOut(
        id=user.id,
        username=user.username,
        role=user.role,
        active=user.active,
        created_at=user.created_at,
        auth=via,
        csrf_token=csrf,
    )


@router.post("/auth/login", response_model=MeOut, summary="Start a cookie session")
async def login(body: Login, request: Request, response: Response, s: Db) -> MeOut:
    svc = services(request)
    client = request.client.host if request.client else "?"
    wait = svc.throttle.begin(body.username, client)
    if wait > 0:
        raise HTTPException(
            429, f"too many failed logins; try again in {int(wait) + 1} s", headers={"Retry-After": str(int(wait) + 1)}
        )
    user = await s.scalar(select(User).where(named(body.username)))
    ok = await hashing(verify_password, body.password, user.password_hash if user else _DUMMY_HASH)
    if user is None or not ok or not user.active:
        raise HTTPException(401, "wrong username or password")
    svc.throttle.succeeded(body.username, client)
    token, csrf = secrets.token_urlsafe(32), secrets.token_urlsafe(24)
    ttl = timedelta(hours=svc.settings.session_ttl_h)
    s.add(
        UserSession(
            user_id=user.id, token_hash=hash_token(token), csrf_hash=hash_token(csrf), expires_at=utcnow() + ttl
        )
    )
    await s.commit()
    secure = svc.settings.cookie_secure or request.url.scheme == "https"  # https as a trusted proxy reports it
    response.set_cookie(
        SESSION_COOKIE, token, max_age=int(ttl.total_seconds()), httponly=True, samesite="lax", secure=secure, path="/"
    )
    response.set_cookie(
        CSRF_COOKIE, csrf, max_age=int(ttl.total_seconds()), httponly=False, samesite="lax", secure=secure, path="/"
    )
    return _me(user, "session", csrf)


@router.post("/auth/logout", status_code=204, summary="End this cookie session")
async def logout(p: Viewer, request: Request, response: Response, s: Db) -> Response:
    cookie = request.cookies.get(SESSION_COOKIE)
    if cookie:
        await s.execute(
            update(UserSession).where(UserSession.token_hash == hash_token(cookie)).values(revoked_at=utcnow())
        )
        await s.commit()
        services(request).credentials_changed()
    out = Response(status_code=204)
    out.delete_cookie(SESSION_COOKIE, path="/")
    out.delete_cookie(CSRF_COOKIE, path="/")
    return out


@router.get("/me", response_model=MeOut)
async def me(p: Viewer) -> MeOut:
    return _me(p.user, p.via)


def _token_out(t: ApiToken, cls: type[T] = TokenOut, **extra: str) -> T:  # type: ignore[assignment]
    return cls(
        id=t.id,
        name=t.name,
        prefix=t.prefix,
        role=t.role or t.user.role,
        created_at=t.created_at,
        expires_at=t.expires_at,
        last_used_at=t.last_used_at,
        revoked=t.revoked_at is not None,
        **extra,
    )


@router.post("/tokens", response_model=TokenCreated, status_code=201, summary="Create an API token (shown once)")
async def create_token(body: TokenCreate, p: Viewer, s: Db) -> TokenCreated:
    # p.role, not the account's: a down-scoped token must not mint a stronger one
    if body.role is not None and not p.role.allows(body.role):
        raise HTTPException(403, f"a token cannot have more than your role ({p.role.value})")
    role = body.role if body.role is not None else (p.role if p.via == "token" else None)
    raw = new_token()
    tok = ApiToken(
        user_id=p.id,
        name=body.name,
        prefix=raw[:12],
        token_hash=hash_token(raw),
        role=role,
        expires_at=utcnow() + timedelta(days=body.expires_in_days) if body.expires_in_days else None,
    )
    s.add(tok)
    await s.commit()
    await s.refresh(tok, ["user"])
    return _token_out(tok, TokenCreated, token=raw)


@router.get("/tokens", response_model=list[TokenOut], summary="Your API tokens (all users' for an admin)")
async def list_tokens(p: Viewer, s: Db) -> list[TokenOut]:
    q = select(ApiToken).order_by(ApiToken.id)
    if not p.role.allows(p.role.ADMIN):
        q = q.where(ApiToken.user_id == p.id)
    return [_token_out(t) for t in (await s.scalars(q)).all()]


@router.delete("/tokens/{token_id}", status_code=204, summary="Revoke an API token")
async def revoke_token(token_id: IdPath, p: Viewer, request: Request, s: Db) -> Response:
    tok = await s.get(ApiToken, token_id)
    if tok is None or (tok.user_id != p.id and not p.role.allows(p.role.ADMIN)):
        raise HTTPException(404, f"no token {token_id}")
    if tok.revoked_at is None:
        tok.revoked_at = utcnow()
        await s.commit()
        services(request).credentials_changed()
    return Response(status_code=204)
