"""The micro-caches: one lookup per key however many requests wait, and a clear() that beats lookups in flight."""

from __future__ import annotations

import asyncio

from server.api.cache import CommitCounter, CredentialCache, ResponseCache


async def test_credential_lookups_are_shared_and_clear_wins_over_a_lookup_in_flight() -> None:
    cache = CredentialCache(ttl_s=5)
    calls = 0
    gate = asyncio.Event()

    async def lookup() -> str:
        nonlocal calls
        calls += 1
        await gate.wait()
        return f"answer{calls}"

    waiting = [asyncio.ensure_future(cache.resolve("k", lookup)) for _ in range(20)]
    await asyncio.sleep(0)
    cache.clear()  # e.g. the token was revoked while the lookup read the row
    gate.set()
    assert {await w for w in waiting} == {"answer1"} and calls == 1
    assert await cache.resolve("k", lookup) == "answer2"  # not stored: asked again after the clear


async def test_response_cache_rebuilds_after_a_commit() -> None:
    counter = CommitCounter()
    cache = ResponseCache(counter, max_age_s=10, stale_ok_s=0.0)
    n = 0

    async def build() -> bytes:
        nonlocal n
        n += 1
        return str(n).encode()

    assert await cache.get_or_build("k", build) == b"1"
    assert await cache.get_or_build("k", build) == b"1"
    counter.bump()
    assert await cache.get_or_build("k", build) == b"2"  # no stale serving when stale_ok_s is 0
