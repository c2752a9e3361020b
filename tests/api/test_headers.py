"""Security headers (issue 19, finding 6): dashboard pages carry a CSP that runs only this service's scripts,
every response says nosniff and same-origin referrers, and the 3-D viewer keeps its own stricter sandbox."""

from __future__ import annotations

from tests.helpers.api import ADMIN_PASSWORD, running_app
from tests.helpers.db import ONLY_SQLITE


@ONLY_SQLITE
async def test_pages_api_and_viewer_headers(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False) as (_app, c):
        login = await c.get("/login")
        await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        pages = [login] + [await c.get(u) for u in ("/trials", "/trials/new", "/metrics", "/api/docs")]
        for r in pages:
            assert r.status_code == 200, r.url
            csp = r.headers["content-security-policy"]
            assert "default-src 'self'" in csp and "script-src 'self'" in csp and "unsafe" not in csp, r.url
            assert r.headers["x-content-type-options"] == "nosniff"
            assert r.headers["referrer-policy"] == "same-origin"
            assert "<script>" not in r.text  # no inline script left (JSON data blocks are not scripts)
        api = await c.get("/api/trials")
        assert api.headers["x-content-type-options"] == "nosniff" and "content-security-policy" not in api.headers
        viewer = await c.get("/viewer/")
        assert viewer.headers["content-security-policy"].startswith("sandbox allow-scripts")  # its own, kept
        assert viewer.headers["x-content-type-options"] == "nosniff"
