"""``sgtm bench api``: latency of ``GET /api/trials`` under N concurrent clients while simulated trials run, against
a real ``sgtm serve`` process on a fresh database."""

from __future__ import annotations

import asyncio
import contextlib
import re
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import httpx
from tqdm import tqdm

from server.testing.live_server import start, wait_for
from server.testing.postgres import scratch_database


def percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q * (len(xs) - 1)))] if xs else float("nan")


async def _load(
    url: str, headers: dict, clients: int, duration_s: float, warmup_s: float, progress: bool
) -> tuple[list[float], int]:
    lat: list[float] = []
    errors = 0
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=url, headers=headers, limits=limits, timeout=30) as c:
        t_start = time.perf_counter()
        end = t_start + warmup_s + duration_s
        bar = tqdm(total=round(warmup_s + duration_s), unit="s", desc="load", disable=not progress)

        async def client() -> None:
            nonlocal errors
            while (now := time.perf_counter()) < end:
                r = await c.get("/api/trials", params={"limit": 50})
                dt = time.perf_counter() - now
                if r.status_code != 200:
                    errors += 1
                elif now - t_start >= warmup_s:
                    lat.append(dt)

        async def tick() -> None:
            while time.perf_counter() < end:
                await asyncio.sleep(1)
                bar.update(1)

        await asyncio.gather(tick(), *(client() for _ in range(clients)))
        bar.close()
    return lat, errors


_UNIT_MS = {"us": 1e-3, "ms": 1.0, "s": 1000.0}


def _wrk_ms(text: str) -> float:
    m = re.fullmatch(r"([\d.]+)(us|ms|s)", text.strip())
    if m is None:
        raise ValueError(f"unexpected wrk latency {text!r}")
    return float(m.group(1)) * _UNIT_MS[m.group(2)]


def _wrk(url: str, headers: dict, clients: int, duration_s: float, warmup_s: float) -> dict:
    """Closed-loop load from wrk (C, one thread): each connection sends its next request when the last returns."""
    hdr = [a for k, v in headers.items() for a in ("-H", f"{k}: {v}")]
    base = ["wrk", "-t1", f"-c{clients}", *hdr]
    subprocess.run([*base, f"-d{max(1, round(warmup_s))}s", url], capture_output=True, check=True)
    out = subprocess.run(
        [*base, f"-d{round(duration_s)}s", "--latency", url], capture_output=True, text=True, check=True
    ).stdout
    pct = {p: _wrk_ms(v) for p, v in re.findall(r"^\s+(50|75|90|99)%\s+(\S+)$", out, re.M)}
    mx = re.search(r"Latency\s+\S+\s+\S+\s+(\S+)", out)
    reqs = re.search(r"(\d+) requests in", out)
    bad = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    sock = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", out)
    n = int(reqs.group(1)) if reqs else 0
    return {
        "requests": n,
        "errors": (int(bad.group(1)) if bad else 0) + (sum(int(x) for x in sock.groups()) if sock else 0),
        "rps": round(n / duration_s, 1),
        "p50_ms": round(pct["50"], 2),
        "p90_ms": round(pct["90"], 2),
        "p99_ms": round(pct["99"], 2),
        "max_ms": round(_wrk_ms(mx.group(1)), 2) if mx else None,
        "client": "wrk",
    }


def _httpx(url: str, headers: dict, clients: int, duration_s: float, warmup_s: float, progress: bool) -> dict:
    lat, errors = asyncio.run(_load(url, headers, clients, duration_s, warmup_s, progress))
    ms = [x * 1000 for x in lat]
    return {
        "requests": len(ms),
        "errors": errors,
        "rps": round(len(ms) / duration_s, 1),
        "p50_ms": round(percentile(ms, 0.5), 2),
        "p90_ms": round(percentile(ms, 0.9), 2),
        "p99_ms": round(percentile(ms, 0.99), 2),
        "max_ms": round(max(ms), 2) if ms else None,
        "mean_ms": round(statistics.fmean(ms), 2) if ms else None,
        "client": "httpx",
    }


def run(
    clients: int = 50,
    duration_s: float = 20.0,
    sim_trials: int = 2,
    listed: int = 50,
    database_url: str | None = None,
    progress: bool = True,
    warmup_s: float = 3.0,
    client: str = "auto",
) -> dict:
    with contextlib.ExitStack() as stack:
        scratch = stack.enter_context(scratch_database(database_url, "sgtm_bench")) if database_url else None
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="sgtm-bench-api-"))
        srv = start(Path(tmp) / "data", database_url=scratch, workers=max(1, sim_trials))
        try:
            h = srv.token()
            c = httpx.Client(base_url=srv.url, headers=h, timeout=30)
            sims = [
                c.post("/api/trials", json={"tier": 1, "seed": i, "time_cap_s": 3600}).json()["id"]
                for i in range(sim_trials)
            ]
            # the rest of the listed page: queued behind the busy workers, then cancelled (they stay listed)
            for i in range(max(0, listed - sim_trials)):
                tid = c.post("/api/trials", json={"tier": i % 3, "seed": 1000 + i}).json()["id"]
                c.post(f"/api/trials/{tid}/cancel")
            wait_for(
                lambda: all(c.get(f"/api/trials/{t}").json()["actions"] >= 1 for t in sims),
                180,
                "the simulated trials to be under way",
            )
            use_wrk = client == "wrk" or (client == "auto" and shutil.which("wrk") is not None)
            if use_wrk:
                load = _wrk(f"{srv.url}/api/trials?limit=50", h, clients, duration_s, warmup_s)
            else:
                load = _httpx(srv.url, h, clients, duration_s, warmup_s, progress)
            still = [c.get(f"/api/trials/{t}").json()["status"] for t in sims]
            events = sum(len(c.get(f"/api/trials/{t}/events", params={"limit": 10000}).json()) for t in sims)
            for t in sims:
                c.post(f"/api/trials/{t}/cancel")
        finally:
            srv.stop()
    return {
        "clients": clients,
        "duration_s": duration_s,
        **load,
        "sim_trials": sim_trials,
        "sim_status_at_end": still,
        "sim_events_logged": events,
        "listed": listed,
        "database": "postgresql" if database_url else "sqlite",
        "target_p99_ms": 50.0,
    }


def describe(r: dict) -> list[str]:
    ok = "met" if r["p99_ms"] <= r["target_p99_ms"] else "MISSED"
    return [
        f"GET /api/trials?limit=50 ({r['listed']} trials, {r['database']}), {r['clients']} concurrent clients, "
        f"{r['duration_s']:g} s, {r['sim_trials']} simulated trials running ({', '.join(r['sim_status_at_end'])})",
        f"  load from {r['client']}: requests {r['requests']} ({r['rps']} /s), errors {r['errors']}",
        f"  latency ms: p50 {r['p50_ms']}  p90 {r['p90_ms']}  p99 {r['p99_ms']}  max {r['max_ms']}",
        f"  target p99 <= {r['target_p99_ms']:g} ms: {ok}",
    ]
