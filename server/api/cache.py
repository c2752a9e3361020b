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

    def __init__(
        self, counter: CommitCounter, max_age_s: float = 1.0, stale_ok_s: float = 0.5, max_entries: int = 256
    ) -> None:
        self.counter, self.max_age_s, self.stale_ok_s, self.max_entries = counter, max_age_s, stale_ok_s, max_entries
        self._d: OrderedDict[str, tuple[int, float, bytes]] = OrderedDict()
        self._building: dict[str, asyncio.Future[bytes]] = {}
        self._building_version: dict[str, int] = {}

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
        pending = self._building.get(key)
        if pending is not None and self._building_version.get(key) != self.counter.value:
            pending = None  # that build started before a commit this request may depend on: build anew
            self._building.pop(key, None)
        return await asyncio.shield(pending or self._refresh(key, build))

    def _refresh(self, key: str, build: Callable[[], Awaitable[bytes]]) -> asyncio.Future[bytes]:
        pending = self._building.get(key)
        if pending is not None:
            return pending
        version, started = self.counter.value, time.monotonic()

        async def run() -> bytes:
            try:
                body = await build()
                self._put(key, version, started, body)
                return body
            finally:
                if self._building.get(key) is fut:
                    self._building.pop(key, None)
                    self._building_version.pop(key, None)

        fut = asyncio.ensure_future(run())
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())  # a failed refresh is retried next time
        self._building[key] = fut
        self._building_version[key] = version
        return fut

    def _put(self, key: str, version: int, started: float, body: bytes) -> None:
        """Stamped with the build's start: the body shows the database as it was then, not when it finished."""
        self._d[key] = (version, started, body)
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
        self._generation = 0  # bumped by clear(): lookups begun before it must not store their answers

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
        generation = self._generation

        async def run() -> Any:
            try:
                value = await lookup()
            except BaseException:
                self._d.pop(key, None)  # revoked or expired: the next request asks the database and is refused
                raise
            finally:
                if self._pending.get(key) is fut:
                    self._pending.pop(key, None)
            if generation != self._generation:
                return value
            if len(self._d) >= self.max_entries:
                self._d.clear()
            self._d[key] = (time.monotonic(), value)
            return value

        fut = asyncio.ensure_future(run())
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())
        self._pending[key] = fut
        return fut

    def clear(self) -> None:
        """Forget every answer, and every lookup in flight (it may have read the row before the change)."""
        self._generation += 1
        self._d.clear()
        self._pending.clear()
