"""Reading a trial's server-sent events as a browser would."""

from __future__ import annotations

import time

import httpx


def read_sse(
    client: httpx.Client, url: str, headers: dict, stop_after: int | None = None, stamp: bool = False
) -> list[dict]:
    """Server-sent events (id, event, data) until ``end`` or ``stop_after`` events; with ``stamp``, each also
    carries ``received``, the wall-clock time its last line arrived."""
    out: list[dict] = []
    cur: dict = {}
    with client.stream("GET", url, headers={**headers, "Accept": "text/event-stream"}, timeout=300) as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if not line:
                if "event" in cur:
                    if stamp:
                        cur["received"] = time.time()
                    out.append(cur)
                    if cur["event"] == "end" or (stop_after and len(out) >= stop_after):
                        return out
                cur = {}
            elif line.startswith(":"):
                continue
            else:
                k, _, v = line.partition(": ")
                cur[k] = v
    return out
