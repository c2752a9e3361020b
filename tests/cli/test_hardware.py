"""`sgtm doctor` and `sgtm serve --backend robot` as a lab runs them: one-line errors, a non-zero exit on failure."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

SGTM = [sys.executable, "-m", "server.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*SGTM, *args], capture_output=True, text=True, timeout=120)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_doctor_names_a_bad_config_and_fails_without_a_controller(tmp_path):
    res = run("doctor", "--robot-config", str(tmp_path / "missing.toml"))
    assert res.returncode == 2 and "No such file" in res.stderr and "Traceback" not in res.stderr
    lab = tmp_path / "lab.toml"
    lab.write_text(f'[yumi]\nhost = "127.0.0.1"\nport = {_free_port()}\n[calibration]\nfile = "cal.json"\n')
    res = run("doctor", "--robot-config", str(lab), "--json")
    assert res.returncode == 1, res.stderr
    out = json.loads(res.stdout)
    checks = {c["name"]: c for c in out["checks"]}
    assert not out["ok"] and not checks["controller"]["ok"] and not checks["calibration file"]["ok"]
    assert "cal.json" in checks["calibration file"]["detail"]


def test_serve_with_the_robot_needs_a_valid_lab_config(tmp_path):
    res = run("serve", "--backend", "robot", "--data-dir", str(tmp_path), "--port", str(_free_port()))
    assert res.returncode == 2 and "--robot-config" in res.stderr
    bad = tmp_path / "lab.toml"
    bad.write_text("[yumi]\nport = 80\n")
    res = run(
        "serve",
        "--backend",
        "robot",
        "--robot-config",
        str(bad),
        "--data-dir",
        str(tmp_path),
        "--port",
        str(_free_port()),
    )
    assert res.returncode == 2 and "[yumi] host is missing" in res.stderr and "Traceback" not in res.stderr


def test_hil_serve_names_a_bad_fault():
    for fault, needle in (("bogus", "expected estop"), ("supervision", "needs @SECONDS"), ("estop@soon", "a number")):
        res = run("hil", "serve", "--fault", fault)
        assert res.returncode == 2 and needle in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_bench_pointcloud_names_bad_arguments():
    res = run("bench", "pointcloud", "--repeats", "0")
    assert res.returncode == 2 and "--repeats must be at least 1" in res.stderr and "Traceback" not in res.stderr
