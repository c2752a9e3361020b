"""``sgtm bench scale``: the measured terms of the scale model for simulated batches.

A simulated trial costs one core for its wall time (physics is single-threaded) and writes its event stream
through the database; trials share nothing else. So the batch rate of N machines with c cores is the smaller of
``N·c·3600 / cpu_s`` (cores) and ``3600 · commits_per_s / events_per_trial`` (the database, which takes every
event as its own transaction). This bench measures the second term's parts on the database given: it replays a
recorded trial's events through the runner's own ingest (``TrialIngest``) from 1, 2, 4 … writers at once, as
fast as the database takes them, and reads the first term from a protocol log's wall times.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from server.config import Settings
from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.jobs.bus import EventBus
from server.jobs.ingest import TrialIngest
from server.jobs.launch import new_trial
from server.testing.postgres import scratch_database

Progress = Callable[[str], None]
NIGHT_TRIALS = 1000
NIGHT_HOURS = 10.0


def read_events(path: Path) -> list[dict[str, Any]]:
    """A recorded trial's events (``events.jsonl`` of ``sgtm trial --out``), as the worker sent them."""
    events = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    if not events:
        raise ValueError(f"{path}: no events")
    return events


def trial_cost(logs: Sequence[Path]) -> dict[str, Any]:
    """Wall seconds per simulated trial from protocol logs (``sgtm bench trials --log``): one core each."""
    walls = [
        float(json.loads(line)["result"]["wall_s"]) for p in logs for line in p.read_text().splitlines() if line.strip()
    ]
    if not walls:
        raise ValueError("the protocol logs hold no trials")
    return {"trials": len(walls), "mean_wall_s": round(statistics.fmean(walls), 1), "max_wall_s": round(max(walls), 1)}


async def _replay(db_url: str, data: Path, events: list[dict[str, Any]], writers: int) -> float:
    """Seconds for ``writers`` concurrent trials to commit every event of ``events`` each."""
    engine = make_engine(db_url)
    sm = make_sessionmaker(engine)
    try:
        async with sm() as s, s.begin():
            trials = [new_trial(Settings(), {"tier": 0, "seed": i}, user_id=None) for i in range(writers)]
            s.add_all(trials)
        ids = [t.id for t in trials]
        bus = EventBus()

        async def write(trial_id: int) -> None:
            ingest = TrialIngest(sm, bus, data, trial_id, 1)
            for e in events:
                await ingest.event(e)

        t0 = time.perf_counter()
        await asyncio.gather(*(write(i) for i in ids))
        return time.perf_counter() - t0
    finally:
        await engine.dispose()


def run(
    events_file: Path,
    logs: Sequence[Path] = (),
    database_url: str | None = None,
    writers: Sequence[int] = (1, 2, 4, 8),
    progress: Progress | None = None,
) -> dict[str, Any]:
    say = progress or (lambda _m: None)
    events = read_events(events_file)
    event_bytes = sum(len(json.dumps(e)) for e in events)
    out: dict[str, Any] = {
        "events_file": str(events_file),
        "events_per_trial": len(events),
        "event_kb_per_trial": round(event_bytes / 1024, 1),
        "database": "postgresql" if database_url else "sqlite",
        "ingest": [],
    }
    frames = events_file.parent / "frames"
    if frames.is_dir():  # sgtm trial --out keeps them beside the events: what the service's disk takes per trial
        out["frame_mb_per_trial"] = round(sum(f.stat().st_size for f in frames.iterdir()) / 2**20, 1)
    for n in writers:
        with contextlib.ExitStack() as stack:
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="sgtm-bench-scale-")))
            db_url = stack.enter_context(scratch_database(database_url)) if database_url else f"sqlite:///{tmp / 'db'}"
            asyncio.run(upgrade_async(db_url))
            say(f"{n} writer(s): {n * len(events)} events")
            dt = asyncio.run(_replay(db_url, tmp, events, n))
        rate = n * len(events) / dt
        out["ingest"].append(
            {
                "writers": n,
                "events": n * len(events),
                "seconds": round(dt, 2),
                "events_per_s": round(rate, 1),
                "trials_per_h": round(3600 * rate / len(events)),
            }
        )
    best = max(r["events_per_s"] for r in out["ingest"])
    out["db_trials_per_h"] = round(3600 * best / len(events))
    if logs:
        cost = trial_cost(logs)
        out["trial_cost"] = cost
        per_core = 3600 / cost["mean_wall_s"]
        need = NIGHT_TRIALS / NIGHT_HOURS
        out["model"] = {
            "trials_per_h_per_core": round(per_core, 2),
            "night": {
                "trials": NIGHT_TRIALS,
                "hours": NIGHT_HOURS,
                "cores_needed": round(need / per_core, 1),
                "database_load": round(need / out["db_trials_per_h"], 4),
            },
        }
    return out


def describe(r: dict[str, Any]) -> list[str]:
    lines = [
        f"recorded trial: {r['events_per_trial']} events, {r['event_kb_per_trial']} KB of JSON ({r['events_file']})",
        f"ingest into {r['database']}, each event its own transaction, as fast as it takes them:",
    ]
    if "frame_mb_per_trial" in r:
        lines.insert(1, f"  and {r['frame_mb_per_trial']} MB of camera frames (PNG) per trial for the service's disk")
    for i in r["ingest"]:
        lines.append(
            f"  {i['writers']} writer(s): {i['events_per_s']} events/s ({i['seconds']} s for {i['events']}), "
            f"{i['trials_per_h']} trials/h of events"
        )
    if "model" in r:
        c, m = r["trial_cost"], r["model"]
        n = m["night"]
        lines += [
            f"simulated trial: {c['mean_wall_s']} s of one core (mean of {c['trials']} logged; longest "
            f"{c['max_wall_s']} s) -> {m['trials_per_h_per_core']} trials/h per core",
            f"{n['trials']} trials in {n['hours']:g} h: {n['cores_needed']} cores; the database at "
            f"{100 * n['database_load']:.2f} % of what it takes",
        ]
    return lines
