"""``sgtm bench scale``: a recorded trial's events replayed through the runner's ingest into real databases, and
the model's terms computed from a protocol log."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.bench import scale
from server.cli import main
from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.db.models import EventRecord, FrameRecord

EVENTS = [
    {"seq": 0, "t": 0.0, "type": "trial_started", "config": {"tier": 0, "seed": 0}, "cap_s": 600.0},
    {"seq": 1, "t": 0.6, "type": "captured", "frame_id": 0, "purpose": "perceive"},
    {"seq": 2, "t": 0.8, "type": "perceived", "frame_id": 0, "endpoints": [], "knots": []},
    {"seq": 3, "t": 1.0, "type": "action_started", "index": 0, "primitive": "shake"},
    {"seq": 4, "t": 20.0, "type": "action_finished", "index": 0, "primitive": "shake", "outcome": "ok"},
    {"seq": 5, "t": 21.0, "type": "trial_finished", "result": {"reason": "terminated", "failure_modes": ["F"]}},
]


@pytest.fixture
def recorded(tmp_path: Path) -> Path:
    p = tmp_path / "trial" / "events.jsonl"
    (p.parent / "frames").mkdir(parents=True)
    (p.parent / "frames" / "00000_gray.png").write_bytes(b"\0" * 2**20)
    p.write_text("".join(json.dumps(e) + "\n" for e in EVENTS))
    return p


def test_the_replay_commits_every_event_through_the_ingest(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'db'}"
    asyncio.run(upgrade_async(url))
    seconds = asyncio.run(scale._replay(url, tmp_path, EVENTS, 3))
    assert seconds > 0

    async def counts() -> tuple[int, int]:
        engine = make_engine(url)
        async with make_sessionmaker(engine)() as s:
            n = await s.scalar(select(func.count()).select_from(EventRecord))
            f = await s.scalar(select(func.count()).select_from(FrameRecord))
        await engine.dispose()
        return int(n or 0), int(f or 0)

    assert asyncio.run(counts()) == (3 * len(EVENTS), 3)


def test_the_model_from_a_log_and_the_ingest_rates(recorded: Path, tmp_path: Path) -> None:
    log = tmp_path / "log.jsonl"
    log.write_text("".join(json.dumps({"result": {"wall_s": w}}) + "\n" for w in (300.0, 500.0)))
    r = scale.run(recorded, [log], writers=(1, 2))
    assert r["events_per_trial"] == len(EVENTS) and r["frame_mb_per_trial"] == 1.0
    assert [i["events"] for i in r["ingest"]] == [len(EVENTS), 2 * len(EVENTS)]
    assert all(i["events_per_s"] > 0 for i in r["ingest"])
    assert r["trial_cost"]["mean_wall_s"] == 400.0 and r["model"]["trials_per_h_per_core"] == 9.0
    assert r["model"]["night"]["cores_needed"] == pytest.approx(100 / 9.0, abs=0.05)
    assert any("trials/h per core" in line for line in scale.describe(r))


def test_the_cli_names_a_missing_file(capsys, tmp_path: Path) -> None:
    assert main(["bench", "scale", "--events", str(tmp_path / "none.jsonl")]) == 2
    assert "none.jsonl: no such file" in capsys.readouterr().err
