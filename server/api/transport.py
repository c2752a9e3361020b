"""The HTTP connection limits uvicorn lacks, and how ``sgtm serve`` runs uvicorn.

uvicorn times out only idle keep-alive connections: a client that sends half its headers, or less body than its
Content-Length, holds a connection for ever, and httptools takes headers of any size. ``GuardedHttpTools`` adds
a deadline for the headers, an inactivity deadline for the body, and a header-size cap (431); uvicorn's
``limit_concurrency`` caps the connections. The access log loses the ``ticket=`` of 3-D view URLs.
"""

from __future__ import annotations

import asyncio
import logging
import re
from dataclasses import dataclass
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

_TICKET = re.compile(r"(ticket=)[^&\s]+")


@dataclass(frozen=True)
class ConnectionLimits:
    header_timeout_s: float = 10.0  # from the connection (or the request's first byte) to the end of its headers
    body_timeout_s: float = 30.0  # the longest pause between two pieces of a request body
    max_header_bytes: int = 16 * 1024  # request line and headers together; larger is a 431
    max_connections: int = 1000  # beyond it uvicorn answers 503


def _reply(transport: asyncio.BaseTransport, status: bytes, msg: bytes) -> None:
    if transport.is_closing():
        return
    head = b"HTTP/1.1 " + status + b"\r\ncontent-type: text/plain; charset=utf-8\r\nconnection: close\r\n"
    transport.write(head + b"content-length: " + str(len(msg)).encode() + b"\r\n\r\n" + msg)  # type: ignore[attr-defined]
    transport.close()


class GuardedHttpTools(HttpToolsProtocol):
    """uvicorn's httptools protocol with header and body deadlines and a header-size cap."""

    limits = ConnectionLimits()

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._header_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._header_bytes = 0
        self._refused = False

    # deadlines
    def _arm_header_deadline(self) -> None:
        if self._header_timer is None:
            self._header_timer = self.loop.call_later(self.limits.header_timeout_s, self._headers_too_slow)

    def _disarm(self) -> None:
        for timer in (self._header_timer, self._body_timer):
            if timer is not None:
                timer.cancel()
        self._header_timer = self._body_timer = None

    def _arm_body_deadline(self) -> None:
        if self._body_timer is not None:
            self._body_timer.cancel()
        self._body_timer = self.loop.call_later(self.limits.body_timeout_s, self._body_too_slow)

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        self._refused = True
        _reply(self.transport, b"408 Request Timeout", b"request headers not received in time")

    def _body_too_slow(self) -> None:
        self._body_timer = None
        if not self.transport.is_closing():
            self.transport.close()  # the app sees a disconnect

    def _count(self, n: int) -> None:
        self._header_bytes += n
        if self._header_bytes > self.limits.max_header_bytes and not self._refused:
            self._refused = True
            self._disarm()
            _reply(
                self.transport,
                b"431 Request Header Fields Too Large",
                f"request headers over {self.limits.max_header_bytes} bytes".encode(),
            )

    # asyncio and parser callbacks
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_header_deadline()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._header_bytes = 0
        self._arm_header_deadline()

    def on_url(self, url: bytes) -> None:
        self._count(len(url))
        if not self._refused:
            super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._count(len(name) + len(value) + 4)
        if not self._refused:
            super().on_header(name, value)

    def on_headers_complete(self) -> None:
        if self._refused:
            return
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None
        super().on_headers_complete()
        if any(n in (b"content-length", b"transfer-encoding") for n, _ in self.headers):
            self._arm_body_deadline()

    def on_body(self, body: bytes) -> None:
        if self._refused:
            return
        self._arm_body_deadline()
        super().on_body(body)

    def on_message_complete(self) -> None:
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None
        if not self._refused:
            super().on_message_complete()


class RedactTickets(logging.Filter):
    """Take the credential out of ``…?ticket=…`` paths in uvicorn's access log."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple) and len(record.args) >= 3:
            path = record.args[2]
            if isinstance(path, str):
                record.args = (*record.args[:2], _TICKET.sub(r"\1REDACTED", path), *record.args[3:])
        return True


def redact_access_log() -> None:
    log = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, RedactTickets) for f in log.filters):
        log.addFilter(RedactTickets())


def uvicorn_options(limits: ConnectionLimits) -> dict[str, Any]:
    """The uvicorn.run / uvicorn.Config arguments that apply ``limits``. Forwarded headers are the app's business
    (server/app.py trusts them only from the configured proxies), so uvicorn's own handling is off."""
    guarded = type("GuardedHttpToolsConfigured", (GuardedHttpTools,), {"limits": limits})
    return {"http": guarded, "limit_concurrency": limits.max_connections, "proxy_headers": False}
