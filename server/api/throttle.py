"""Failed-login rate limiting: after N failures for one username or one client address within a window, further
attempts are refused with 429 until the oldest failure leaves the window.

An attempt counts as a failure from the moment it starts (before the password is checked) and is taken back only
if it succeeds, so parallel guesses cannot slip past the limit while the first ones are being verified.
"""

from __future__ import annotations

import time
from collections import deque

ADDRESS_FACTOR = 4  # the address limit is looser: several people may share a lab's NAT
MAX_KEYS = 10_000  # beyond this many tracked names/addresses, expired ones are pruned


class LoginThrottle:
    def __init__(self, max_failures: int, window_s: float) -> None:
        self.max_failures, self.window_s = max_failures, window_s
        self._fails: dict[str, deque[float]] = {}

    @staticmethod
    def _keys(username: str, client: str) -> tuple[str, str]:
        return f"user:{username.lower()}", f"ip:{client}"

    def _recent(self, key: str, now: float) -> deque[float] | None:
        q = self._fails.get(key)
        if q is None:
            return None
        while q and now - q[0] > self.window_s:
            q.popleft()
        if not q:
            del self._fails[key]
            return None
        return q

    def begin(self, username: str, client: str) -> float:
        """Start an attempt: 0 if allowed (it now counts as a failure until ``succeeded``), else the seconds to
        wait."""
        now = time.monotonic()
        wait = 0.0
        for key in self._keys(username, client):
            q = self._recent(key, now)
            limit = self.max_failures * (1 if key.startswith("user:") else ADDRESS_FACTOR)
            if q is not None and len(q) >= limit:
                wait = max(wait, self.window_s - (now - q[len(q) - limit]))
        if wait > 0:
            return wait
        if len(self._fails) > MAX_KEYS:
            for key in list(self._fails):
                self._recent(key, now)
        for key in self._keys(username, client):
            self._fails.setdefault(key, deque()).append(now)
        return 0.0

    def succeeded(self, username: str, client: str) -> None:
        """The attempt was right: the username's failures are forgiven and the address's attempt is taken back."""
        user_key, ip_key = self._keys(username, client)
        self._fails.pop(user_key, None)
        q = self._fails.get(ip_key)
        if q:
            q.pop()
            if not q:
                del self._fails[ip_key]
