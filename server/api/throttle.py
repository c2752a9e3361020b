"""Failed-login throttling that slows a guesser without locking the owner out.

Failures are counted per (username, client address): after ``free_failures`` of them, each further attempt from
that address for that name waits ``backoff_base_s * 2**k`` after the last failure (k = failures past the free
ones), up to ``backoff_max_s``. The same name from another address is not slowed, so nobody can lock an account
by guessing at it. An address also has a cap on its failures over all names within the window, which stops one
machine from spraying guesses across accounts.

An attempt counts as a failure from the moment it starts (before the password is checked) and is taken back only
if it succeeds, so parallel guesses cannot slip past the limit while the first ones are being verified.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from server.db.usernames import username_key

MAX_KEYS = 10_000  # beyond this many tracked keys, expired ones are pruned


@dataclass(frozen=True)
class ThrottlePolicy:
    free_failures: int = 5  # per (username, address) before the backoff starts
    backoff_base_s: float = 1.0  # the first wait; it doubles with each further failure
    backoff_max_s: float = 60.0
    window_s: float = 300.0  # failures older than this are forgotten
    address_failures: int = 20  # per address over all usernames within the window (a lab's NAT shares one)


class LoginThrottle:
    def __init__(self, policy: ThrottlePolicy, clock: Callable[[], float] = time.monotonic) -> None:
        self.policy, self._clock = policy, clock
        self._fails: dict[str, deque[float]] = {}

    @staticmethod
    def _keys(username: str, client: str) -> tuple[str, str]:
        return f"pair:{username_key(username)}\x00{client}", f"ip:{client}"

    def _recent(self, key: str, now: float) -> deque[float] | None:
        q = self._fails.get(key)
        if q is None:
            return None
        while q and now - q[0] > self.policy.window_s:
            q.popleft()
        if not q:
            del self._fails[key]
            return None
        return q

    def _wait(self, username: str, client: str, now: float) -> float:
        pol = self.policy
        pair_key, ip_key = self._keys(username, client)
        wait = 0.0
        pair = self._recent(pair_key, now)
        if pair is not None and len(pair) >= pol.free_failures:
            delay = min(pol.backoff_base_s * 2 ** (len(pair) - pol.free_failures), pol.backoff_max_s)
            wait = pair[-1] + delay - now
        ip = self._recent(ip_key, now)
        if ip is not None and len(ip) >= pol.address_failures:
            wait = max(wait, pol.window_s - (now - ip[len(ip) - pol.address_failures]))
        return wait

    def begin(self, username: str, client: str) -> float:
        """Start an attempt: 0 if allowed (it now counts as a failure until ``succeeded``), else the seconds to
        wait."""
        now = self._clock()
        wait = self._wait(username, client, now)
        if wait > 0:
            return wait
        if len(self._fails) > MAX_KEYS:
            for key in list(self._fails):
                self._recent(key, now)
        for key in self._keys(username, client):
            self._fails.setdefault(key, deque()).append(now)
        return 0.0

    def succeeded(self, username: str, client: str) -> None:
        """The attempt was right: this name's failures from this address are forgiven and the address's attempt
        is taken back."""
        pair_key, ip_key = self._keys(username, client)
        self._fails.pop(pair_key, None)
        q = self._fails.get(ip_key)
        if q:
            q.pop()
            if not q:
                del self._fails[ip_key]
