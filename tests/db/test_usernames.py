"""Usernames: NFKC-normalised, compared without case, letters/digits/_.- with at least one letter or digit."""

from __future__ import annotations

import pytest

from server.db.usernames import normalise_username, username_key, username_problem


def test_spellings_of_one_name_share_a_key() -> None:
    assert {username_key(n) for n in ("admin", "Admin", "ADMIN", "Ａｄｍｉｎ", " admin")} == {"admin"}
    assert normalise_username("Ｌａｂ２") == "Lab2"


@pytest.mark.parametrize("name", [".", "..", "---", "_", "a b", "ümlaut", "x" * 65, ""])
def test_bad_names_are_refused_with_a_reason(name: str) -> None:
    assert username_problem(normalise_username(name)) is not None


@pytest.mark.parametrize("name", ["admin", "lab-2", "j.doe", "_bot1", "A"])
def test_good_names_pass(name: str) -> None:
    assert username_problem(name) is None
