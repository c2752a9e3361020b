"""Failed-login rate limiting: after N failures for one username or one client address within a window, further
attempts are refused with 429 until the oldest failure leaves the window."""

from __future__ import annotations

import time
from collections import defaultdict, deque


class LoginThrottle:
    def __init__(self, max_failures: int, window_s: float) -> None:
        self.max_failures, self.window_s = max_failures, window_s
        self._fails: dict[str, deque[float]] = defaultdict(deque)

    def _keys(self, username: str, client: str) -> tuple[str, str]:
        return f"user:{username.lower()}", f"ip:{client}"

    def _trim(self, key: str, now: float) -> deque[float]:
        q = self._fails[key]
        while q and now - q[0] > self.window_s:
            q.popleft()
        return q

    def retry_after(self, username: str, client: str) -> float:
        """Seconds until another attempt is allowed (0: allowed now)."""
        now = time.monotonic()
        wait = 0.0
        for key in self._keys(username, client):
            q = self._trim(key, now)
            # the address limit is looser: several people may share a lab's NAT
            limit = self.max_failures * (1 if key.startswith("user:") else 4)
            if len(q) >= limit:
                wait = max(wait, self.window_s - (now - q[len(q) - limit]))
        return wait

    def failed(self, username: str, client: str) -> None:
        now = time.monotonic()
        for key in self._keys(username, client):
            self._trim(key, now).append(now)

    def succeeded(self, username: str) -> None:
        self._fails.pop(f"user:{username.lower()}", None)
