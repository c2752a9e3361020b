"""Usernames: stored NFKC-normalised, unique without regard to case, and made of letters, digits and ``_.-``
with at least one letter or digit (so no ``.``, ``..`` or punctuation-only names)."""

from __future__ import annotations

import re
import unicodedata

from sqlalchemy import ColumnElement, func

from server.db.models import User

MAX_LENGTH = 64
_ALLOWED = re.compile(r"[A-Za-z0-9_.-]+")
_ALNUM = re.compile(r"[A-Za-z0-9]")


def normalise_username(name: str) -> str:
    """The stored spelling: NFKC (so a full-width ``Ａｄｍｉｎ`` is ``Admin``), surrounding spaces removed."""
    return unicodedata.normalize("NFKC", name).strip()


def username_key(name: str) -> str:
    """What makes two usernames the same: the normalised spelling without case (``lower``, as SQL folds it)."""
    return normalise_username(name).lower()


def named(name: str) -> ColumnElement[bool]:
    """The condition selecting the user called ``name``, in any case or Unicode spelling."""
    return func.lower(User.username) == username_key(name)


def username_problem(name: str) -> str | None:
    """Why ``name`` (already normalised) cannot be a username, or None."""
    if not 1 <= len(name) <= MAX_LENGTH:
        return f"a username has 1 to {MAX_LENGTH} characters"
    if _ALLOWED.fullmatch(name) is None:
        return "a username uses only letters, digits and _ . -"
    if _ALNUM.search(name) is None:
        return "a username needs at least one letter or digit"
    return None
