"""The `sgtm` command line, run as a user would: a subprocess, exit codes, JSON on stdout, errors on stderr."""

import json
import subprocess
import sys

import numpy as np
import pytest

from server.sim import curves

SGTM = [sys.executable, "-m", "server.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*SGTM, *args], capture_output=True, text=True, timeout=600)


def test_sim_scene_json_and_files(tmp_path):
    out = tmp_path / "scene"
    res = run("sim", "scene", "--tier", "1", "--seed", "3", "--knot", "overhand", "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    obj = json.loads(res.stdout)
    assert obj["tier"] == 1 and obj["seed"] == 3
    assert obj["n_vertices"] == 201
    assert obj["length_m"] == pytest.approx(2.7, rel=0.01)
    topo = obj["topology"]
    assert topo["knot_type"] == "3_1" and topo["n_knots"] == 1
    a, b, t = topo["intervals"][0]
    assert 0 <= a < b <= 1 and t == "3_1"
    cable = np.load(out / "cable.npy")
    assert cable.shape == (201, 3) and cable.dtype == np.float64
    scene = json.loads((out / "scene.json").read_text())
    assert scene["topology"] == topo
    # The saved cable reads back with the same topology.
    again = run("topology", str(out / "cable.npy"), "--json")
    assert again.returncode == 0
    assert json.loads(again.stdout)["knot_type"] == "3_1"


def test_topology_reports_bad_files_and_keeps_going(tmp_path):
    good = tmp_path / "good.json"
    core = curves.knot_core("overhand", 0.13, 0.0025)
    up = np.array([0.0, 0.05, 0.0])
    knot = np.vstack([core[0] + up + [0.4, 0, 0], core[0] + up, core, core[-1] + up, core[-1] + up - [0.4, 0, 0]])
    good.write_text(json.dumps((knot * 100).tolist()))  # centimetres: units do not matter
    short = tmp_path / "short.npy"
    np.save(short, np.zeros((3, 3)))
    nan = tmp_path / "nan.npy"
    np.save(nan, np.full((10, 3), np.nan))
    flat = tmp_path / "flat.npy"
    np.save(flat, np.zeros((10, 2)))
    junk = tmp_path / "junk.json"
    junk.write_text("{not json")
    res = run(
        "topology", str(good), str(short), str(nan), str(flat), str(junk), str(tmp_path / "missing.npy"), "--json"
    )
    assert res.returncode != 0
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    assert len(lines) == 1
    assert lines[0]["file"] == str(good)
    assert set(lines[0]) >= {"knot_type", "determinant", "alexander_omega", "n_knots", "intervals", "untangled"}
    assert lines[0]["knot_type"] == "3_1" and lines[0]["untangled"] is False
    err = res.stderr.splitlines()
    assert len(err) == 5
    assert "Traceback" not in res.stderr
    for path, word in (
        (short, "at least 4"),
        (nan, "NaN"),
        (flat, "N x 3"),
        (junk, "invalid JSON"),
        (tmp_path / "missing.npy", "no such file"),
    ):
        assert any(str(path) in line and word in line for line in err), (path, err)


def test_bad_arguments_get_a_usage_error_not_a_traceback():
    res = run("sim", "scene", "--tier", "5", "--seed", "0")
    assert res.returncode == 2
    assert "invalid choice" in res.stderr and "Traceback" not in res.stderr


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("perceive") / "scene"
    res = run("sim", "scene", "--tier", "1", "--seed", "3", "--knot", "figure8", "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    return out


def test_scene_folder_holds_a_frame_and_labels(scene_dir):
    for name in ("depth.npy", "gray.png", "points.npy", "camera.json", "labels.json"):
        assert (scene_dir / name).is_file(), name
    cam = json.loads((scene_dir / "camera.json").read_text())
    assert cam["shape"] == [772, 1032] and len(cam["T_base_camera"]) == 4
    depth = np.load(scene_dir / "depth.npy")
    assert depth.dtype == np.float32 and depth.shape == (772, 1032)
    assert np.load(scene_dir / "points.npy").shape == (772, 1032, 3)


def test_perceive_prints_the_schema_for_each_backend_and_the_labels(scene_dir):
    outs = {}
    for args in (["--backend", "classical"], ["--backend", "oracle"], ["--labels"]):
        res = run("perceive", str(scene_dir), *args, "--json")
        assert res.returncode == 0, res.stderr
        outs[args[-1]] = obj = json.loads(res.stdout)
        for e in obj["endpoints"]:
            assert len(e["px"]) == 2 and 0 <= e["score"] <= 1
        for k in obj["knots"]:
            assert len(k["box"]) == 4 and k["class"] in ("overhand", "figure8") and len(k["pull_points"]) == 2
    assert "timing_ms" in outs["classical"] and "timing_ms" not in outs["--labels"]
    assert [k["box"] for k in outs["oracle"]["knots"]] == [k["box"] for k in outs["--labels"]["knots"]]
    human = run("perceive", str(scene_dir))
    assert human.returncode == 0 and "endpoint(s)" in human.stdout and "knot(s)" in human.stdout


def test_perceive_errors_are_one_line(tmp_path, scene_dir):
    res = run("perceive", str(tmp_path / "nowhere"))
    assert res.returncode == 2 and res.stderr.strip() == f"sgtm: error: {tmp_path / 'nowhere'}: not a folder"
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("depth.npy", "points.npy", "camera.json"):
        (broken / name).write_bytes((scene_dir / name).read_bytes())
    res = run("perceive", str(broken))
    assert res.returncode == 2 and "gray.png: missing" in res.stderr and "Traceback" not in res.stderr
    res = run("perceive", str(broken), "--labels")
    assert res.returncode == 2 and "labels.json: missing" in res.stderr


def test_bench_perception_json(tmp_path):
    res = run("bench", "perception", "--n", "1", "--seed", "4", "--views", "0", "--json")
    assert res.returncode == 0, res.stderr
    fig = json.loads(res.stdout)
    for key in ("endpoints", "knots", "knots_with_class", "per_tier", "stop_condition", "ms"):
        assert key in fig
    assert fig["endpoints"]["tp"] + fig["endpoints"]["fn"] == 2  # a tier-0 scene: both ends in view
    assert fig["ms"]["render_median"] > 0
    bad = run("bench", "perception", "--n", "0", "--seed", "1")
    assert bad.returncode == 2 and "--n must be at least 1" in bad.stderr


@pytest.mark.slow
def test_one_short_trial_end_to_end(tmp_path):
    out = tmp_path / "trial"
    res = run(
        "trial", "--tier", "0", "--seed", "1", "--perception", "oracle", "--time-cap", "45", "--out", str(out), "--json"
    )
    assert res.returncode == 0, res.stderr
    r = json.loads(res.stdout)
    for key in (
        "untangled",
        "terminated",
        "termination_correct",
        "false_termination",
        "actions",
        "time_to_untangle_s",
        "time_to_terminate_s",
        "knots_untangled",
        "failure_modes",
        "sim_rtf",
    ):
        assert key in r
    assert r["untangled"] and r["time_to_untangle_s"] == 0.0  # tier 0 starts untangled
    assert r["actions"] >= 1 and r["sim_rtf"] > 0
    # The action mix adds up: every action is one primitive's, and its timings cover the trial clock.
    mix = r["action_mix"]
    assert sum(p["count"] for p in mix["per_primitive"].values()) == mix["actions"] == r["actions"]
    assert sum(sum(p["outcomes"].values()) for p in mix["per_primitive"].values()) == r["actions"]
    booked = sum(
        p[k] for p in mix["per_primitive"].values() for k in ("robot_s", "capture_s", "perception_s", "planning_s")
    )
    assert booked + mix["between_actions_s"] == pytest.approx(r["duration_s"], abs=0.05)
    assert booked == pytest.approx(r["duration_s"], rel=0.2)  # nearly all of it inside action cycles
    assert set(mix["recovery_shakes"]) == {"no_grasp", "unreachable", "grasp_missed", "fault", "other"}
    assert r["wall_profile"]["physics_s"] > 0 and r["wall_profile"]["render_s"] > 0
    lines = (out / "events.jsonl").read_text().splitlines()
    events = [json.loads(x) for x in lines]
    assert [e["seq"] for e in events] == list(range(len(events)))
    kinds = {e["type"] for e in events}
    assert {"trial_started", "captured", "perceived", "action_started", "ground_truth", "trial_finished"} <= kinds
    assert events[-1]["type"] == "trial_finished" and events[-1]["result"]["actions"] == r["actions"]
    frames = sorted((out / "frames").glob("*_gray.png"))
    assert len(frames) == sum(e["type"] == "captured" for e in events)
    assert (out / "camera.json").exists()


def test_trial_rejects_bad_input_in_one_line():
    res = run("trial", "--tier", "1", "--seed", "0", "--perception", "learned-v9")
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "perception backend" in res.stderr
    res = run("bench", "trials", "--tiers", "0,5", "--per-tier", "1")
    assert res.returncode == 2 and "tiers must be 0, 1 or 2" in res.stderr


@pytest.mark.slow
def test_bench_trials_on_a_local_ray_cluster_logs_each_trial(tmp_path):
    log = tmp_path / "ray.jsonl"
    args = ["bench", "trials", "--tiers", "0", "--per-tier", "1", "--time-cap", "5", "--workers", "1", "--json"]
    res = run(*args, "--ray", "local", "--log", str(log))
    assert res.returncode == 0, res.stderr
    rows = [json.loads(x) for x in log.read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["spec"]["tier"] == 0 and rows[0]["result"]["actions"] >= 1
    assert json.loads(res.stdout)  # the tables over the log
    res = run(*args, "--ray", "127.0.0.1:1")
    assert res.returncode == 2 and "cannot reach the Ray cluster at 127.0.0.1:1" in res.stderr
    assert "Traceback" not in res.stderr
