"""Protocol logs: a run resumes from its log without running a trial twice, and the report reads the log."""

import json
import os
import subprocess
import sys

import pytest

from server.bench import trial_log
from server.core import TrialSpec

SGTM = [sys.executable, "-m", "server.cli"]


def sgtm(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    full = {**os.environ, **(env or {})}
    return subprocess.run([*SGTM, *args], capture_output=True, text=True, timeout=900, env=full)


def _row(seed: int) -> dict:
    return {"spec": TrialSpec(tier=0, seed=seed).to_dict(), "result": {"actions": 1}}


def test_pending_skips_logged_specs_and_counts_repeats():
    specs = [TrialSpec(tier=0, seed=s) for s in (0, 1, 2)] + [TrialSpec(tier=0, seed=1)]
    todo = trial_log.pending(specs, [_row(1), _row(5)])
    assert [s.seed for s in todo] == [0, 2, 1]  # seed 1 is logged once, so one of its two runs remains


def test_a_torn_last_line_is_ignored_and_a_bad_line_is_named(tmp_path):
    log = tmp_path / "log.jsonl"
    log.write_text(json.dumps(_row(0)) + "\n" + json.dumps(_row(1))[:30])
    assert [r["spec"]["seed"] for r in trial_log.read(log)] == [0]
    assert trial_log.drop_torn_tail(log)  # a resumed run appends after whole lines only
    assert log.read_text() == json.dumps(_row(0)) + "\n"
    log.write_text("not json\n" + json.dumps(_row(0)) + "\n")
    with pytest.raises(trial_log.TrialLogError, match="line 1"):
        trial_log.read(log)


@pytest.mark.slow
def test_resume_runs_only_the_missing_trials_and_reports_the_whole_log(tmp_path):
    log = tmp_path / "protocol.jsonl"
    common = [
        "bench",
        "trials",
        "--tiers",
        "0",
        "--perception",
        "oracle",
        "--time-cap",
        "5",
        "--workers",
        "1",
        "--log",
        str(log),
        "--json",
    ]
    first = sgtm(*common, "--per-tier", "1")
    assert first.returncode == 0, first.stderr
    assert len(log.read_text().splitlines()) == 1
    again = sgtm(*common, "--per-tier", "1")
    assert again.returncode == 2 and "--resume" in again.stderr  # never appends a second copy silently
    more = sgtm(*common, "--per-tier", "2", "--resume")
    assert more.returncode == 0, more.stderr
    rows = [json.loads(x) for x in log.read_text().splitlines()]
    assert sorted(r["spec"]["seed"] for r in rows) == [0, 1]  # seed 1 added, 0 not run again
    assert json.loads(more.stdout)["tier0"]["trials"] == 2  # the tables cover the whole log
    done = sgtm(*common, "--per-tier", "2", "--resume")
    assert done.returncode == 0 and len(log.read_text().splitlines()) == 2
    other = sgtm(*[a if a != "oracle" else "classical" for a in common], "--per-tier", "2", "--resume")
    assert other.returncode == 2 and "perception 'oracle'" in other.stderr
    assert all("action_mix" in r["result"] for r in rows)
    # the suite's trials run on its coarse cable: the log says so, and never mixes in trials on another cable
    cable = int(os.environ["SGTM_SIM_CABLE_VERTICES"])
    assert {r["cable_vertices"] for r in rows} == {cable} and "not the protocol's figures" in more.stderr
    mixed = sgtm(*common, "--per-tier", "3", "--resume", env={"SGTM_SIM_CABLE_VERTICES": "151"})
    assert mixed.returncode == 2 and f"{cable}-vertex cable" in mixed.stderr, mixed.stderr
    bad = sgtm(*common, "--per-tier", "3", "--resume", env={"SGTM_SIM_CABLE_VERTICES": "many"})
    assert bad.returncode == 2 and "SGTM_SIM_CABLE_VERTICES must be a whole number" in bad.stderr, bad.stderr
    rep = sgtm("trials", "report", str(log), "--json")
    assert rep.returncode == 0, rep.stderr
    t0 = json.loads(rep.stdout)["tiers"]["0"]
    assert t0["trials"] == 2 and t0["paper"]["mean_actions"] == 4.33
    assert sum(p["per_trial"] for p in t0["per_primitive"].values()) == pytest.approx(t0["mean_actions"], abs=0.02)
    text = sgtm("trials", "report", str(log))
    assert text.returncode == 0 and "recovery shakes" in text.stdout and "Tier 0 (no knots)" in text.stdout
    assert json.loads(rep.stdout)["tables"]["tier0"]["verified"]["n"] == 2
    missing = sgtm("trials", "report", str(tmp_path / "nope.jsonl"))
    assert missing.returncode == 2 and "no such log file" in missing.stderr
