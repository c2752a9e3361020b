"""User management (admin only)."""

from __future__ import annotations

from typing import Any, cast

from fastapi import APIRouter, HTTPException, Request
from sqlalchemy import CursorResult, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession

from server.api.deps import Admin, Db, IdPath, hashing, services
from server.api.schemas import UserCreate, UserOut, UserPatch
from server.db.base import utcnow
from server.db.credentials import hash_password
from server.db.models import ApiToken, Role, User, UserSession
from server.db.usernames import named

router = APIRouter(prefix="/users", tags=["users"])


def user_out(u: User) -> UserOut:
    return UserOut(id=u.id, username=u.username, role=u.role, active=u.active, created_at=u.created_at)


@router.post("", response_model=UserOut, status_code=201)
async def create_user(body: UserCreate, p: Admin, s: Db) -> UserOut:
    if await s.scalar(select(User.id).where(named(body.username))) is not None:
        raise HTTPException(409, f"username {body.username!r} is taken")
    u = User(
        username=body.username, password_hash=await hashing(hash_password, body.password), role=body.role, active=True
    )
    s.add(u)
    try:
        await s.commit()
    except IntegrityError:  # a concurrent request took the name between the check and the insert
        raise HTTPException(409, f"username {body.username!r} is taken") from None
    return user_out(u)


@router.get("", response_model=list[UserOut])
async def list_users(p: Admin, s: Db) -> list[UserOut]:
    return [user_out(u) for u in (await s.scalars(select(User).order_by(User.id))).all()]


async def _demote_unless_last_admin(s: AsyncSession, u: User, body: UserPatch) -> bool:
    """Take an admin's role or access in one conditional UPDATE that holds only while another active admin
    remains, so two admins demoting each other at once cannot leave none. SQLite runs the statement under its
    write lock; on PostgreSQL the active admins' rows are locked first, so the second of two concurrent
    demotions waits, then counts again without the first."""
    if s.get_bind().dialect.name == "postgresql":
        admins = select(User.id).where(User.role == Role.ADMIN, User.active.is_(True))
        await s.execute(admins.with_for_update(key_share=True))  # FOR NO KEY UPDATE: token rows still reference them
    others = (
        select(func.count())
        .select_from(User)
        .where(User.role == Role.ADMIN, User.active.is_(True), User.id != u.id)
        .scalar_subquery()
    )
    values = {k: v for k, v in (("role", body.role), ("active", body.active)) if v is not None}
    res = await s.execute(
        update(User).where(User.id == u.id, others >= 1).values(**values).execution_options(synchronize_session=False)
    )
    if cast(CursorResult[Any], res).rowcount != 1:
        await s.rollback()
        return False
    await s.refresh(u)
    return True


@router.patch("/{user_id}", response_model=UserOut)
async def patch_user(user_id: IdPath, body: UserPatch, p: Admin, request: Request, s: Db) -> UserOut:
    u = await s.get(User, user_id)
    if u is None:
        raise HTTPException(404, f"no user {user_id}")
    losing_admin = (
        u.role == Role.ADMIN
        and u.active
        and ((body.role is not None and body.role != Role.ADMIN) or body.active is False)
    )
    if losing_admin and not await _demote_unless_last_admin(s, u, body):
        raise HTTPException(409, "this is the last active admin; make another admin first")
    if body.password is not None:
        u.password_hash = await hashing(hash_password, body.password)
        # a new password ends the user's browser sessions (API tokens are separate credentials and stay)
        await s.execute(
            update(UserSession)
            .where(UserSession.user_id == u.id, UserSession.revoked_at.is_(None))
            .values(revoked_at=utcnow())
        )
    if body.role is not None:
        u.role = body.role
    if body.active is False:
        # disabling ends every credential: enabling the account again must not bring old sessions or tokens back
        now = utcnow()
        for model in (UserSession, ApiToken):
            await s.execute(
                update(model).where(model.user_id == u.id, model.revoked_at.is_(None)).values(revoked_at=now)
            )
    if body.active is not None:
        u.active = body.active
    await s.commit()
    services(request).credentials_changed()  # role and access changes apply to open sessions and tokens at once
    return user_out(u)
