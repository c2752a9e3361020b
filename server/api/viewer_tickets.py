"""Tickets for the 3-D view. The view runs in a sandboxed page (its own origin and renderer process, so its WebGL
work never stalls the dashboard), which carries no cookies; the trial page hands it a signed ticket instead. A
ticket names one trial and the credential it was issued to (a cookie session or an API token), so logging out or
revoking the token ends it; it also expires."""

from __future__ import annotations

import base64
import hashlib
import hmac
import re
import secrets
import time
from dataclasses import dataclass
from typing import Literal

_FORM = re.compile(r"([st])([0-9]{1,10})\.([0-9]{1,10})\.([0-9]{1,12})\.([A-Za-z0-9_-]{24})")


@dataclass(frozen=True)
class Ticket:
    kind: Literal["s", "t"]  # issued to a cookie session (s) or an API token (t)
    credential_id: int
    trial_id: int
    expires: int


class ViewerTickets:
    """Issue and check HMAC-signed tickets. The key lives in this process only: a restart voids every ticket
    (the page gets a new one when it reloads the view)."""

    def __init__(self, ttl_s: float = 300.0, key: bytes | None = None) -> None:
        self.ttl_s = ttl_s
        self._key = key or secrets.token_bytes(32)

    def _sign(self, body: str) -> str:
        mac = hmac.new(self._key, body.encode(), hashlib.sha256).digest()[:18]
        return base64.urlsafe_b64encode(mac).decode()

    def issue(self, kind: Literal["s", "t"], credential_id: int, trial_id: int, now: float | None = None) -> str:
        body = f"{kind}{credential_id}.{trial_id}.{int((now or time.time()) + self.ttl_s)}"
        return f"{body}.{self._sign(body)}"

    def check(self, ticket: str | None, trial_id: int, now: float | None = None) -> Ticket | None:
        """The ticket if it is well formed, genuine, for this trial and unexpired; else None."""
        m = _FORM.fullmatch(ticket or "")
        if m is None:
            return None
        kind, cred, trial, exp, mac = m.groups()
        if not hmac.compare_digest(mac.encode(), self._sign(f"{kind}{cred}.{trial}.{exp}").encode()):
            return None
        t = Ticket(kind, int(cred), int(trial), int(exp))  # type: ignore[arg-type]
        if t.trial_id != trial_id or t.expires < (now or time.time()):
            return None
        return t
