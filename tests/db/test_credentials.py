"""Passwords are scrypt hashes with a per-password salt; tokens are stored only as SHA-256."""

from __future__ import annotations

from server.db.credentials import hash_password, hash_token, new_token, verify_password


def test_password_hash_verifies_only_the_password() -> None:
    h = hash_password("correct horse")
    assert h.startswith("scrypt$") and "correct horse" not in h
    assert verify_password("correct horse", h)
    assert not verify_password("correct hors", h)
    assert hash_password("correct horse") != h  # salted


def test_malformed_hash_is_rejected_not_raised() -> None:
    assert not verify_password("x", "not-a-hash")
    assert not verify_password("x", "scrypt$a$b$c$d$e")


def test_tokens_are_random_and_hashed() -> None:
    a, b = new_token(), new_token()
    assert a != b and a.startswith("sgtm_") and len(a) > 40
    assert len(hash_token(a)) == 64 and a not in hash_token(a)
