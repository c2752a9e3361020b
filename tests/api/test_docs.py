"""The API document and its page (issue 19, finding 10): for signed-in users, or for anyone with
SGTM_PUBLIC_DOCS (as ``make run`` sets it); the page's Swagger files are vendored, not from a CDN."""

from __future__ import annotations

from tests.helpers.api import ADMIN_PASSWORD, running_app
from tests.helpers.db import ONLY_SQLITE


@ONLY_SQLITE
async def test_docs_need_a_login_unless_public(tmp_path, db_url) -> None:
    async with running_app(tmp_path / "d", db_url, run_jobs=False) as (_app, c):
        assert (await c.get("/api/openapi.json")).status_code == 401
        r = await c.get("/api/docs")
        assert r.status_code == 303 and r.headers["location"].startswith("/login")
        await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        assert (await c.get("/api/openapi.json")).json()["info"]["title"] == "SGTM cable untangling"
        page = await c.get("/api/docs")
        assert page.status_code == 200 and "cdn" not in page.text.lower()
        assert "<script>" not in page.text  # no inline script: the page CSP forbids it
        for src in (
            "/static/vendor/swagger-ui/swagger-ui-bundle.js",
            "/static/vendor/swagger-ui/swagger-ui.css",
            "/static/api-docs.js",
        ):
            assert src in page.text
            assert (await c.get(src)).status_code == 200, src
    async with running_app(tmp_path / "e", db_url, run_jobs=False, public_docs=True) as (_app, c):
        assert (await c.get("/api/openapi.json")).status_code == 200
        assert (await c.get("/api/docs")).status_code == 200


def test_make_run_serves_public_docs() -> None:
    from pathlib import Path

    run = Path(__file__).parents[2].joinpath("Makefile").read_text().split("\nrun:", 1)[1].split("\n\n", 1)[0]
    assert "SGTM_PUBLIC_DOCS=" in run
