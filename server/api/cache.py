"""Micro-caches that keep hot reads off the database: list responses keyed by a commit counter, and resolved
credentials. Writes through this process invalidate at once; writes by other processes show within the max age."""

from __future__ import annotations

import asyncio
import time
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Any


class CommitCounter:
    """Bumped after every commit of this service's sessions: anything cached under an older value is stale."""

    def __init__(self) -> None:
        self.value = 0

    def bump(self, *_: Any) -> None:
        self.value += 1


class ResponseCache:
    """Serialized responses by key. An entry is current while no commit happened and it is younger than
    ``max_age_s`` (other processes' writes). After a commit, an entry younger than ``stale_ok_s`` is still served
    while one background task rebuilds it: under load, waiting on the rebuild would stall every client at once."""

    def __init__(self, counter: CommitCounter, max_age_s: float = 1.0, stale_ok_s: float = 0.5,
                 max_entries: int = 256) -> None:
        self.counter, self.max_age_s, self.stale_ok_s, self.max_entries = counter, max_age_s, stale_ok_s, max_entries
        self._d: OrderedDict[str, tuple[int, float, bytes]] = OrderedDict()
        self._building: dict[str, asyncio.Future[bytes]] = {}

    def get(self, key: str) -> bytes | None:
        """The current body (no commit since it was built, within the max age), else None."""
        hit = self._d.get(key)
        if hit is None or hit[0] != self.counter.value or time.monotonic() - hit[1] > self.max_age_s:
            return None
        return hit[2]

    async def get_or_build(self, key: str, build: Callable[[], Awaitable[bytes]]) -> bytes:
        """The cached body, or one build shared by every request that misses at the same time."""
        hit = self._d.get(key)
        if hit is not None:
            version, at, body = hit
            age = time.monotonic() - at
            changed = version != self.counter.value
            if (not changed and age <= self.max_age_s) or age <= self.stale_ok_s:
                if changed or age > self.max_age_s / 2:
                    self._refresh(key, build)  # refresh ahead, off this request's path
                return body
        return await asyncio.shield(self._refresh(key, build))

    def _refresh(self, key: str, build: Callable[[], Awaitable[bytes]]) -> asyncio.Future[bytes]:
        pending = self._building.get(key)
        if pending is not None:
            return pending
        version = self.counter.value

        async def run() -> bytes:
            try:
                body = await build()
                self._put(key, version, body)
                return body
            finally:
                self._building.pop(key, None)

        fut = asyncio.ensure_future(run())
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())  # a failed refresh is retried next time
        self._building[key] = fut
        return fut

    def _put(self, key: str, version: int, body: bytes) -> None:
        self._d[key] = (version, time.monotonic(), body)
        self._d.move_to_end(key)
        while len(self._d) > self.max_entries:
            self._d.popitem(last=False)


class CredentialCache:
    """Resolved tokens and sessions for ``ttl_s``, refreshed ahead of expiry by one background lookup per key, so
    a burst of requests never queues identical lookups. Cleared when this process revokes or changes an account;
    revocations by other processes take effect within ``ttl_s``."""

    def __init__(self, ttl_s: float = 5.0, max_entries: int = 1024) -> None:
        self.ttl_s, self.max_entries = ttl_s, max_entries
        self._d: dict[str, tuple[float, Any]] = {}
        self._pending: dict[str, asyncio.Future[Any]] = {}

    async def resolve(self, key: str, lookup: Callable[[], Awaitable[Any]]) -> Any:
        hit = self._d.get(key)
        if hit is not None:
            age = time.monotonic() - hit[0]
            if age <= self.ttl_s:
                if age > self.ttl_s / 2:
                    self._lookup(key, lookup)
                return hit[1]
        return await asyncio.shield(self._lookup(key, lookup))

    def _lookup(self, key: str, lookup: Callable[[], Awaitable[Any]]) -> asyncio.Future[Any]:
        pending = self._pending.get(key)
        if pending is not None:
            return pending

        async def run() -> Any:
            try:
                value = await lookup()
            except BaseException:
                self._d.pop(key, None)  # revoked or expired: the next request asks the database and is refused
                raise
            finally:
                self._pending.pop(key, None)
            if len(self._d) >= self.max_entries:
                self._d.clear()
            self._d[key] = (time.monotonic(), value)
            return value

        fut = asyncio.ensure_future(run())
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())
        self._pending[key] = fut
        return fut

    def clear(self) -> None:
        self._d.clear()
