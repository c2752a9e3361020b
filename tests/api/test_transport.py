"""Connection limits of ``sgtm serve`` (issue 19, findings 2, 4 and 5): slow headers and bodies are cut off,
huge headers are a 431, connections are capped, /api/health keeps answering under a bounded slowloris, the
access log never holds a viewer ticket, and a forged X-Forwarded-For from an untrusted client is ignored."""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Iterator
from urllib.parse import urlsplit

import httpx
import pytest

from server.api.transport import ConnectionLimits, RedactTickets, uvicorn_options
from server.testing.live_server import LiveServer, start

HEADER_S, BODY_S = 2.0, 2.0


@pytest.fixture(scope="module")
def srv(tmp_path_factory) -> Iterator[LiveServer]:
    env = {
        "SGTM_HEADER_TIMEOUT_S": str(HEADER_S),
        "SGTM_BODY_TIMEOUT_S": str(BODY_S),
        "SGTM_MAX_CONNECTIONS": "100",
    }
    s = start(tmp_path_factory.mktemp("transport"), env=env, extra_args=("--no-runner",))
    yield s
    s.stop()


def _sock(srv: LiveServer, first: bytes = b"") -> socket.socket:
    u = urlsplit(srv.url)
    s = socket.create_connection((u.hostname, u.port), timeout=10)
    if first:
        s.sendall(first)
    return s


def _closed_within(s: socket.socket, limit_s: float) -> tuple[float, bytes]:
    """Read until the server closes; the time it took and what it sent."""
    t0, got = time.monotonic(), b""
    s.settimeout(limit_s)
    try:
        while chunk := s.recv(4096):
            got += chunk
    except TimeoutError:
        return float("inf"), got
    except ConnectionResetError:
        pass
    return time.monotonic() - t0, got


def test_partial_headers_are_cut_off_with_408(srv: LiveServer) -> None:
    s = _sock(srv, b"GET /api/health HTTP/1.1\r\nHost: x\r\nX-Slow: ")
    took, got = _closed_within(s, HEADER_S + 5)
    assert took <= HEADER_S + 2 and got.startswith(b"HTTP/1.1 408"), (took, got)
    s.close()


def test_a_body_shorter_than_its_length_is_cut_off(srv: LiveServer) -> None:
    head = b"POST /api/auth/login HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n"
    s = _sock(srv, head + b'{"username"')
    took, _ = _closed_within(s, BODY_S + 5)
    assert took <= BODY_S + 2, took
    s.close()


def test_headers_over_16_kb_are_431(srv: LiveServer) -> None:
    r = httpx.get(f"{srv.url}/api/health", headers={"X-Big": "a" * 100_000}, timeout=10)
    assert r.status_code == 431
    assert httpx.get(f"{srv.url}/api/health", headers={"X-Fine": "a" * 8_000}, timeout=10).status_code == 200


def test_health_answers_under_a_bounded_slowloris_and_the_cap_holds(srv: LiveServer) -> None:
    slow = [_sock(srv, b"GET / HTTP/1.1\r\nHost: x\r\n") for _ in range(60)]
    for _ in range(5):
        t0 = time.monotonic()
        assert httpx.get(f"{srv.url}/api/health", timeout=5).status_code == 200
        assert time.monotonic() - t0 < 2.0
    more = [_sock(srv) for _ in range(45)]  # 105 open connections: over the cap of 100
    time.sleep(0.3)
    assert httpx.get(f"{srv.url}/api/health", timeout=5).status_code == 503
    deadline = time.monotonic() + HEADER_S + 10
    while time.monotonic() < deadline:  # the header deadline reaps them all, and the service is back
        if httpx.get(f"{srv.url}/api/health", timeout=5).status_code == 200:
            break
        time.sleep(0.5)
    else:
        pytest.fail("the slow connections were never reaped")
    for s in slow + more:
        took, _ = _closed_within(s, 1.0)
        assert took < float("inf")  # closed by the server
        s.close()


def test_forged_forwarded_for_does_not_spread_guesses_over_addresses(srv: LiveServer) -> None:
    codes = [
        httpx.post(
            f"{srv.url}/api/auth/login",
            json={"username": f"nobody{i}", "password": "guess"},
            headers={"X-Forwarded-For": f"203.0.113.{i}"},
            timeout=10,
        ).status_code
        for i in range(24)
    ]
    assert codes[:20] == [401] * 20 and set(codes[20:]) == {429}  # all one address: the per-address cap


def test_the_access_log_redacts_viewer_tickets() -> None:
    rec = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5000", "GET", "/viewer/recordings/3.viser?ticket=s4.3.99.abcdef&x=1", "1.1", 200),
        None,
    )
    assert RedactTickets().filter(rec)
    line = rec.getMessage()
    assert "abcdef" not in line and "ticket=REDACTED&x=1" in line


def test_uvicorn_gets_the_limits_and_no_proxy_handling_of_its_own() -> None:
    opts = uvicorn_options(ConnectionLimits(max_connections=321))
    assert opts["limit_concurrency"] == 321 and opts["proxy_headers"] is False
    assert opts["http"].limits.max_connections == 321
