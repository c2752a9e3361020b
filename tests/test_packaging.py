"""A wheel is the whole product: installed on its own (not the editable checkout) it migrates its database and
serves the dashboard's pages and static files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx

from server.testing.live_server import start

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

    server = start(tmp_path / "data", workers=1, env={**env, "SGTM_VIEWER": "false"}, cwd=tmp_path)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as c:
            login = c.get("/login")
            assert login.status_code == 200 and "<form" in login.text
            for path in ("/static/app.css", "/static/trial.js", "/static/vendor/htmx/htmx.min.js"):
                r = c.get(path)
                assert r.status_code == 200 and len(r.content) > 100, path
            assert c.get("/trials", follow_redirects=False).status_code in (302, 303)  # pages still need a login
    finally:
        server.stop()
