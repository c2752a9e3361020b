"""Request dependencies: the database session, the authenticated principal (session cookie or bearer token,
CSRF-checked for cookie writes), and role requirements."""

from __future__ import annotations

import asyncio
import hmac
import re
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import timedelta
from typing import Annotated, Literal
from urllib.parse import urlsplit

from fastapi import Depends, HTTPException, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BeforeValidator
from sqlalchemy import select, update
from sqlalchemy.ext.asyncio import AsyncSession
from starlette.requests import HTTPConnection

from server.api.state import Services
from server.db.base import utcnow
from server.db.credentials import hash_token
from server.db.models import ApiToken, Role, User, UserSession

SESSION_COOKIE = "sgtm_session"
CSRF_COOKIE = "sgtm_csrf"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
TOKEN_TOUCH = timedelta(seconds=60)  # last_used_at is refreshed at most this often (no write per request)
MAX_ID = 2**31 - 1

# scrypt costs ~50 ms and 16 MiB per call: two threads bound how many run at once, whatever the event loop
_HASHING = ThreadPoolExecutor(max_workers=2, thread_name_prefix="scrypt")


async def hashing(fn, *args):
    """Run a password hash or check on a thread (hashlib.scrypt releases the GIL), never on the event loop."""
    return await asyncio.get_running_loop().run_in_executor(_HASHING, fn, *args)


bearer = HTTPBearer(auto_error=False, description="API token from POST /api/tokens")


def _whole_number(v: object) -> object:
    """Integer path and query parameters are plain digits: ``1.0``, ``+1`` or `` 1`` are refused, not read as 1."""
    if isinstance(v, str) and re.fullmatch(r"-?[0-9]{1,20}", v) is None:
        raise ValueError("must be a whole number written in digits")
    return v


Digits = BeforeValidator(_whole_number)
IdPath = Annotated[int, Digits, Path(ge=1, le=MAX_ID)]


def services(request: Request) -> Services:
    return request.app.state.services


async def db(request: Request) -> AsyncIterator[AsyncSession]:
    async with services(request).sm() as s:
        yield s


Db = Annotated[AsyncSession, Depends(db)]


@dataclass(frozen=True)
class Principal:
    user: User
    role: Role
    via: Literal["session", "token"]
    token_id: int | None = None
    session_id: int | None = None

    @property
    def id(self) -> int:
        return self.user.id


def _unauthorized(msg: str = "not authenticated: log in or send Authorization: Bearer <token>") -> HTTPException:
    return HTTPException(401, msg, headers={"WWW-Authenticate": "Bearer"})


async def principal(
    request: Request, cred: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]
) -> Principal:
    """Who is asking. Resolved credentials are cached briefly, so most requests touch no database here."""
    svc = services(request)
    cache = svc.credentials
    now = utcnow()
    if cred is not None:
        digest = hash_token(cred.credentials)

        async def lookup_token():
            async with svc.sm() as s:
                return await _resolve_token(s, digest, now)

        hit = await cache.resolve("t:" + digest, lookup_token)
        p, expires = hit
        if expires is not None and expires <= now:
            raise _unauthorized("invalid, expired or revoked API token")
        return p
    cookie = request.cookies.get(SESSION_COOKIE)
    if not cookie:
        raise _unauthorized()
    digest = hash_token(cookie)

    async def lookup_session():
        async with svc.sm() as s:
            return await _resolve_session(s, digest)

    hit = await cache.resolve("s:" + digest, lookup_session)
    p, expires, csrf_hash = hit
    if expires <= now:
        raise _unauthorized("session expired: log in again")
    if request.scope.get("method", "GET") not in SAFE_METHODS:  # a websocket handshake is a GET
        sent = request.headers.get(CSRF_HEADER, "")
        if not sent or not hmac.compare_digest(hash_token(sent), csrf_hash):
            raise HTTPException(
                403, f"CSRF check failed: send the {CSRF_HEADER} header with the value of the {CSRF_COOKIE} cookie"
            )
    return p


async def _resolve_token(s: AsyncSession, token_hash: str, now) -> tuple[Principal, object]:
    tok = await s.scalar(select(ApiToken).where(ApiToken.token_hash == token_hash))
    if tok is None or tok.revoked_at is not None or (tok.expires_at and tok.expires_at <= now):
        raise _unauthorized("invalid, expired or revoked API token")
    if not tok.user.active:
        raise _unauthorized("this account is disabled")
    if tok.last_used_at is None or now - tok.last_used_at > TOKEN_TOUCH:
        await s.execute(update(ApiToken).where(ApiToken.id == tok.id).values(last_used_at=now))
        await s.commit()
    role = tok.role if tok.role is not None and tok.user.role.allows(tok.role) else tok.user.role
    return Principal(tok.user, role, "token", tok.id), tok.expires_at


async def _resolve_session(s: AsyncSession, token_hash: str) -> tuple[Principal, object, str]:
    sess = await s.scalar(select(UserSession).where(UserSession.token_hash == token_hash))
    if sess is None or sess.revoked_at is not None or sess.expires_at <= utcnow():
        raise _unauthorized("session expired: log in again")
    if not sess.user.active:
        raise _unauthorized("this account is disabled")
    return Principal(sess.user, sess.user.role, "session", session_id=sess.id), sess.expires_at, sess.csrf_hash


async def optional_principal(request: Request) -> Principal | None:
    """The signed-in user of a browser page, or None (the page then redirects to the login)."""
    try:
        return await principal(request, await bearer(request))
    except HTTPException as e:
        if e.status_code == 401:
            return None
        raise


def same_origin(conn: HTTPConnection) -> bool:
    """Whether a browser request comes from a page of this service (no Origin header: not a browser)."""
    origin = conn.headers.get("origin")
    if origin is None:
        return True
    return urlsplit(origin).netloc == conn.headers.get("host", "")


def require(role: Role):
    """A dependency admitting principals whose role is at least ``role``."""

    async def check(p: Annotated[Principal, Depends(principal)]) -> Principal:
        if not p.role.allows(role):
            raise HTTPException(403, f"this needs the {role.value} role; you are {p.role.value}")
        return p

    return check


Viewer = Annotated[Principal, Depends(require(Role.VIEWER))]
Labeler = Annotated[Principal, Depends(require(Role.LABELER))]
Operator = Annotated[Principal, Depends(require(Role.OPERATOR))]
Admin = Annotated[Principal, Depends(require(Role.ADMIN))]
