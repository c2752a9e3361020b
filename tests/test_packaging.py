"""A wheel is the whole product: installed on its own (not the editable checkout) it migrates its database and
serves the dashboard's pages and static files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import httpx

from server.testing.live_server import start
from server.vision.learned.model_file import sha256_of

REPO = Path(__file__).resolve().parents[1]


def test_a_wheel_install_serves_the_dashboard(tmp_path: Path) -> None:
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run(
        [*pip, "wheel", str(REPO), "--no-deps", "--no-build-isolation", "-w", str(wheels)], check=True, cwd=tmp_path
    )
    (wheel,) = wheels.glob("sgtm-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True)
    env = {**os.environ, "PYTHONPATH": str(site)}  # ahead of the editable checkout on the import path
    where = subprocess.run(
        [sys.executable, "-c", "import server; print(server.__file__)"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert Path(where).is_relative_to(site)

    shipped = json.loads((REPO / "server" / "models" / "manifest.json").read_text())["models"]
    for e in shipped:  # each shipped model is in the wheel, byte for byte
        assert sha256_of(site / "server" / "models" / e["file"]) == e["sha256"], e["file"]

    env = {**env, "SGTM_VIEWER": "false", "SGTM_SHIPPED_MODELS": "true"}
    server = start(tmp_path / "data", workers=1, env=env, cwd=tmp_path)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as c:
            login = c.get("/login")
            assert login.status_code == 200 and "<form" in login.text
            for path in ("/static/app.css", "/static/trial.js", "/static/vendor/htmx/htmx.min.js"):
                r = c.get(path)
                assert r.status_code == 200 and len(r.content) > 100, path
            assert c.get("/trials", follow_redirects=False).status_code in (302, 303)  # pages still need a login
        with httpx.Client(base_url=server.url, timeout=30, headers=server.token()) as c:
            models = c.get("/api/models").json()  # the shipped models entered the registry on first start
            assert sorted((m["role"], m["sha256"], m["active"]) for m in models) == sorted(
                (e["role"], e["sha256"], True) for e in shipped
            )
    finally:
        server.stop()
