"""``sgtm bench soak``: a bounded mix of clients against a real ``sgtm serve`` for M minutes (lists, reads, SSE
streams, logins, a few simulated trials), reporting latency, 5xx answers, the service's memory growth and its
open file descriptors, which must be back to their baseline once the clients have gone."""

from __future__ import annotations

import asyncio
import contextlib
import random
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import httpx

from server.testing.live_server import start
from server.testing.postgres import scratch_database

SOAK_USER, SOAK_PASSWORD = "soak", "soak-password-1"


@dataclass(frozen=True)
class SoakConfig:
    minutes: float = 30.0
    readers: int = 8  # clients looping over lists, trial pages, metrics and health
    streams: int = 2  # clients opening a trial's SSE stream, reading it a while, and closing it
    trial_every_s: float = 120.0  # a short simulated tier-0 trial this often
    trial_cap_s: float = 60.0
    login_every_s: float = 5.0  # a login and logout this often; one wrong password a minute
    warmup_s: float = 60.0  # load before the baseline of memory and descriptors is taken
    settle_s: float = 15.0  # quiet after the load before the final reading
    target_rss_growth_pct: float = 10.0


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise ValueError(f"no VmRSS for process {pid}")


def _fds(pid: int) -> int:
    return len(list(Path(f"/proc/{pid}/fd").iterdir()))


class Tally:
    """Latency and status per request kind."""

    def __init__(self) -> None:
        self.ms: dict[str, list[float]] = defaultdict(list)
        self.status: dict[str, dict[int, int]] = defaultdict(lambda: defaultdict(int))
        self.failures: dict[str, int] = defaultdict(int)  # transport errors: refused, reset, timed out

    async def call(self, kind: str, request: Awaitable[httpx.Response]) -> httpx.Response | None:
        t0 = time.perf_counter()
        try:
            r = await request
        except httpx.HTTPError:
            self.failures[kind] += 1
            return None
        self.ms[kind].append((time.perf_counter() - t0) * 1000)
        self.status[kind][r.status_code] += 1
        return r

    def count_5xx(self) -> int:
        return sum(n for codes in self.status.values() for code, n in codes.items() if code >= 500)


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    s = sorted(values)
    return round(s[min(len(s) - 1, int(q * len(s)))], 2)


async def _pause(seconds: float, until: float) -> None:
    """Sleep, but not past the end of the run."""
    await asyncio.sleep(max(0.0, min(seconds, until - time.monotonic())))


async def _load(url: str, headers: dict[str, str], cfg: SoakConfig, tally: Tally, until: float) -> None:
    rng = random.Random(0)
    trial_ids: list[int] = []

    async with httpx.AsyncClient(base_url=url, headers=headers, timeout=30) as c:

        async def reader() -> None:
            while time.monotonic() < until:
                page = await tally.call("list", c.get("/api/trials", params={"limit": 50}))
                if page is not None and page.status_code == 200:
                    trial_ids[:] = [t["id"] for t in page.json()["items"]] or trial_ids
                if trial_ids:
                    tid = rng.choice(trial_ids)
                    await tally.call("trial", c.get(f"/api/trials/{tid}"))
                await tally.call("metrics", c.get("/api/metrics"))
                await tally.call("health", c.get("/api/health"))
                await asyncio.sleep(rng.uniform(0.05, 0.3))

        async def stream() -> None:
            while time.monotonic() < until:
                if not trial_ids:
                    await asyncio.sleep(1)
                    continue
                tid = rng.choice(trial_ids)
                t0 = time.perf_counter()
                try:
                    async with c.stream(
                        "GET", f"/api/trials/{tid}/events", headers={"Accept": "text/event-stream"}
                    ) as r:
                        tally.status["sse"][r.status_code] += 1
                        tally.ms["sse"].append((time.perf_counter() - t0) * 1000)
                        with contextlib.suppress(TimeoutError):
                            async with asyncio.timeout(rng.uniform(3, 10)):
                                async for _ in r.aiter_bytes():
                                    pass
                except httpx.HTTPError:
                    tally.failures["sse"] += 1

        async def logins() -> None:
            n = 0
            async with httpx.AsyncClient(base_url=url, timeout=30) as anon:
                while time.monotonic() < until:
                    n += 1
                    wrong = n % max(1, round(60 / cfg.login_every_s)) == 0
                    body = {
                        "username": "nobody" if wrong else SOAK_USER,
                        "password": "wrong" if wrong else SOAK_PASSWORD,
                    }
                    r = await tally.call("login", anon.post("/api/auth/login", json=body))
                    if r is not None and r.status_code == 200:
                        csrf = {"X-CSRF-Token": r.json()["csrf_token"]}
                        await tally.call("logout", anon.post("/api/auth/logout", headers=csrf))
                    anon.cookies.clear()
                    await _pause(cfg.login_every_s, until)

        async def trials() -> None:
            seed = 0
            while time.monotonic() < until:
                body = {"tier": 0, "seed": seed, "time_cap_s": cfg.trial_cap_s}
                await tally.call("launch", c.post("/api/trials", json=body))
                seed += 1
                await _pause(cfg.trial_every_s, until)

        tasks = [reader() for _ in range(cfg.readers)] + [stream() for _ in range(cfg.streams)]
        await asyncio.gather(*tasks, logins(), trials())


def run(cfg: SoakConfig, database_url: str | None = None, step: Callable[[str], None] | None = None) -> dict:
    with contextlib.ExitStack() as stack:
        scratch = stack.enter_context(scratch_database(database_url, "sgtm_soak")) if database_url else None
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="sgtm-soak-"))
        srv = start(Path(tmp) / "data", database_url=scratch, workers=1)
        try:
            h = srv.token()
            httpx.post(
                f"{srv.url}/api/users", json={"username": SOAK_USER, "password": SOAK_PASSWORD}, headers=h, timeout=30
            ).raise_for_status()
            pid = srv.proc.pid
            tally = Tally()
            samples: list[tuple[float, float, int]] = []
            start_t = time.monotonic()
            end_t = start_t + cfg.minutes * 60
            base: dict[str, float] = {}

            async def main() -> None:
                load = asyncio.create_task(_load(srv.url, h, cfg, tally, end_t))
                while not load.done():
                    await asyncio.sleep(10)
                    t = time.monotonic() - start_t
                    samples.append((round(t, 1), round(_rss_mb(pid), 1), _fds(pid)))
                    if not base and t >= min(cfg.warmup_s, cfg.minutes * 60 / 2):
                        base.update(rss_mb=samples[-1][1], fds=samples[-1][2])
                    if step is not None:
                        step(f"{t / 60:.1f}/{cfg.minutes:g} min, 5xx {tally.count_5xx()}, rss {samples[-1][1]} MB")
                await load

            asyncio.run(main())
            time.sleep(cfg.settle_s)
            final_rss, final_fds = _rss_mb(pid), _fds(pid)
        finally:
            srv.stop()
    kinds = sorted(tally.ms)
    all_ms = [v for k in kinds if k != "sse" for v in tally.ms[k]]
    growth = 100 * (final_rss - base["rss_mb"]) / base["rss_mb"] if base else float("nan")
    return {
        "config": asdict(cfg),
        "database": "postgresql" if database_url else "sqlite",
        "requests": sum(len(v) for v in tally.ms.values()),
        "server_errors_5xx": tally.count_5xx(),
        "transport_failures": dict(tally.failures),
        "latency_ms": {"p50": _pct(all_ms, 0.5), "p99": _pct(all_ms, 0.99), "max": round(max(all_ms), 2)},
        "by_kind": {
            k: {
                "n": len(tally.ms[k]),
                "p50_ms": _pct(tally.ms[k], 0.5),
                "p99_ms": _pct(tally.ms[k], 0.99),
                "max_ms": round(max(tally.ms[k]), 2),
                "mean_ms": round(statistics.fmean(tally.ms[k]), 2),
                "status": dict(tally.status[k]),
            }
            for k in kinds
        },
        "rss_mb": {"baseline": base.get("rss_mb"), "final": round(final_rss, 1), "growth_pct": round(growth, 2)},
        "fds": {"baseline": base.get("fds"), "final": final_fds},
        "samples": samples,  # (seconds, RSS MB, open descriptors) every 10 s
    }


def describe(r: dict) -> list[str]:
    cfg = r["config"]
    growth_ok = r["rss_mb"]["growth_pct"] <= cfg["target_rss_growth_pct"]
    fds_ok = r["fds"]["final"] <= r["fds"]["baseline"]
    lines = [
        f"soak: {cfg['minutes']:g} min on {r['database']}, {cfg['readers']} readers, {cfg['streams']} SSE clients, "
        f"a login every {cfg['login_every_s']:g} s, a trial every {cfg['trial_every_s']:g} s",
        f"  requests {r['requests']}; 5xx {r['server_errors_5xx']}; transport failures {r['transport_failures'] or 0}",
        f"  latency ms (all but SSE): p50 {r['latency_ms']['p50']}  p99 {r['latency_ms']['p99']}  "
        f"max {r['latency_ms']['max']}",
    ]
    for k, v in r["by_kind"].items():
        codes = ", ".join(f"{c}: {n}" for c, n in sorted(v["status"].items()))
        lines.append(
            f"    {k:<8} n {v['n']:>6}  p50 {v['p50_ms']:>7}  p99 {v['p99_ms']:>8}  max {v['max_ms']:>8}  ({codes})"
        )
    lines += [
        f"  service RSS {r['rss_mb']['baseline']} -> {r['rss_mb']['final']} MB ({r['rss_mb']['growth_pct']:+.1f} %; "
        f"target <= {cfg['target_rss_growth_pct']:g} %: {'met' if growth_ok else 'MISSED'})",
        f"  open descriptors {r['fds']['baseline']} -> {r['fds']['final']} "
        f"({'back to baseline' if fds_ok else 'NOT back to baseline'})",
        f"  5xx target 0: {'met' if r['server_errors_5xx'] == 0 else 'MISSED'}",
    ]
    return lines
