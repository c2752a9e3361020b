"""The dashboard's pages over the ASGI app: sign-in redirects, what each role is offered, filters and paging
over 500 trials, the metrics page with the paper's numbers, and escaping of user text."""

from __future__ import annotations

import re

import httpx
import pytest
from sqlalchemy import update

from server.db.models import FailureRecord, FailureSource, Job, JobStatus, Trial
from server.jobs.launch import new_trial
from server.sgtm.metrics import TrialResult
from tests.helpers.api import ADMIN_PASSWORD, Api, running_app
from tests.helpers.db import ONLY_SQLITE

PAGES = ["/trials", "/trials/new", "/trials/1", "/metrics", "/viewer/"]


async def _cookie_client(api: Api, role: str) -> httpx.AsyncClient:
    pw = "admin-password-1" if role == "admin" else f"{role}-password"
    c, _ = await api.session(role, pw)
    return c


def _result(tier: int, untangled: bool, verified: bool, modes: list[str]) -> dict:
    return TrialResult(
        tier=tier,
        untangled=untangled,
        untangled_at_end=untangled,
        terminated=verified,
        termination_correct=verified,
        false_termination=False,
        actions=4,
        time_to_untangle_s=120.0 if untangled and tier else (0.0 if tier == 0 else None),
        time_to_terminate_s=200.0 if verified else None,
        knots_initial=tier,
        knots_untangled=tier if untangled else 0,
        time_to_untangle_knots_s=[120.0] * tier if untangled else [],
        duration_s=300.0,
        wall_s=100.0,
        reason="terminated" if verified else "time_cap",
        failure_modes=modes,
    ).to_dict()


async def _add_trials(api: Api, n: int, **spec) -> list[int]:
    svc = api.app.state.services
    async with svc.sm() as s:
        rows = [new_trial(svc.settings, {"tier": 1, "seed": i, **spec}, user_id=None) for i in range(n)]
        s.add_all(rows)
        await s.commit()
        return [t.id for t in rows]


async def _finish(api: Api, trial_id: int, result: dict) -> None:
    async with api.app.state.services.sm() as s:
        t = await s.get(Trial, trial_id)
        await s.execute(update(Job).where(Job.id == t.job_id).values(status=JobStatus.SUCCEEDED))
        t.result = result
        for m in result["failure_modes"]:
            s.add(FailureRecord(trial_id=trial_id, mode=m, source=FailureSource.AUTO, note="rule"))
        await s.commit()


@pytest.mark.parametrize("path", PAGES)
@ONLY_SQLITE
async def test_pages_redirect_to_the_login_when_signed_out(api: Api, path: str) -> None:
    r = await api.client.get(path)
    assert r.status_code == 303
    assert r.headers["location"].startswith("/login")


@ONLY_SQLITE
async def test_the_login_page_is_public_and_never_redirects_off_site(api: Api) -> None:
    r = await api.client.get("/login", params={"next": "//evil.example/x"})
    assert r.status_code == 200
    assert 'data-next="/trials"' in r.text
    assert re.search(r'<label for="username">Username</label>', r.text)
    assert re.search(r'<label for="password">Password</label>', r.text)
    assert ">Sign in</button>" in r.text
    assert (await api.client.get("/static/vendor/htmx/htmx.min.js")).status_code == 200
    ok = await api.client.get("/login", params={"next": "/trials/5"})
    assert 'data-next="/trials/5"' in ok.text


@ONLY_SQLITE
async def test_a_viewer_is_offered_no_launch_or_cancel(api: Api) -> None:
    (tid,) = await _add_trials(api, 1)
    viewer = await _cookie_client(api, "viewer")
    operator = await _cookie_client(api, "operator")
    try:
        page = (await viewer.get("/trials")).text
        assert 'href="/trials"' in page and 'href="/metrics"' in page
        assert "/trials/new" not in page
        trial = (await viewer.get(f"/trials/{tid}")).text
        assert 'role="status"' in trial and "queued" in trial
        assert 'id="cancel"' not in trial and 'id="failure-form"' not in trial
        launch = await viewer.get("/trials/new")
        assert launch.status_code == 403 and "operator role" in launch.text
        page = (await operator.get("/trials")).text
        assert 'href="/trials/new"' in page
        trial = (await operator.get(f"/trials/{tid}")).text
        assert 'id="cancel"' in trial and 'id="failure-form"' in trial
        form = (await operator.get("/trials/new")).text
        assert '<label for="tier">Tier</label>' in form and ">Start trial</button>" in form
        assert len(re.findall(r"<label[^>]*>[^<]*\bTier\b", form, re.I)) == 1  # "Tier" names one field only
    finally:
        await viewer.aclose()
        await operator.aclose()


@ONLY_SQLITE
async def test_500_trials_page_and_filter(api: Api) -> None:
    ids = await _add_trials(api, 480)
    ids += await _add_trials(api, 20, perception="oracle")
    await _finish(api, ids[0], _result(1, True, True, []))
    c = await _cookie_client(api, "viewer")
    try:
        first = await c.get("/trials")
        assert "500 trials · page 1 of 10" in first.text
        assert len(re.findall(r'<a href="/trials/\d+">', first.text)) == 50
        assert f'<a href="/trials/{ids[-1]}">' in first.text  # newest first
        last = await c.get("/trials", params={"page": 10})
        assert f'<a href="/trials/{ids[0]}">' in last.text and "untangled · verified" in last.text
        oracle = await c.get("/trials", params={"perception": "oracle"})
        assert "20 trials" in oracle.text
        done = await c.get("/trials", params={"status": "succeeded"})
        assert "1 trial<" in done.text
        frag = await c.get("/trials", params={"page": 2}, headers={"HX-Request": "true"})
        assert frag.text.lstrip().startswith('<div id="trial-table"') and "<html" not in frag.text
        assert 'hx-get="/trials?page=2"' in frag.text  # the live refresh keeps the page
        beyond = await c.get("/trials", params={"page": 0})
        assert beyond.status_code == 422
    finally:
        await c.aclose()


@ONLY_SQLITE
async def test_metrics_page_shows_ours_beside_the_papers(api: Api) -> None:
    ids = await _add_trials(api, 3, tightness="loose")
    await _finish(api, ids[0], _result(1, True, True, []))
    await _finish(api, ids[1], _result(1, True, False, ["C"]))
    await _finish(api, ids[2], _result(1, False, False, ["A", "C"]))
    c = await _cookie_client(api, "viewer")
    try:
        page = (await c.get("/metrics")).text
        assert "3 finished trials" in page
        assert "2/3 (67%) [21%–94%]" in page  # untangled, Wilson 95 %
        assert "4/6 (67%)" in page  # the paper's tier-1 loose untangled
        assert page.count("<svg") == 3 and 'aria-label="Failure-mode counts' in page
        assert "Time to untangle (s, mean)" in page
        none = (await c.get("/metrics", params={"perception": "oracle"})).text
        assert "0 finished trials" in none and "no untangled trials yet" in none
    finally:
        await c.aclose()


@ONLY_SQLITE
async def test_user_text_is_escaped_on_the_trial_page(api: Api) -> None:
    (tid,) = await _add_trials(api, 1)
    r = await api.client.post(
        f"/api/trials/{tid}/failures",
        headers=api.auth("operator"),
        json={"mode": "B", "note": "</script><script>alert(1)</script>"},
    )
    assert r.status_code == 201
    c = await _cookie_client(api, "viewer")
    try:
        page = (await c.get(f"/trials/{tid}")).text
        assert "<script>alert(1)" not in page
        assert (await c.get("/trials/999999")).status_code == 404
    finally:
        await c.aclose()


@ONLY_SQLITE
async def test_the_viewer_page_and_recordings_need_auth(api: Api) -> None:
    (tid,) = await _add_trials(api, 1)
    c = await _cookie_client(api, "viewer")
    try:
        page = await c.get("/viewer/")
        assert page.status_code == 200 and "SandboxWorker" in page.text and "Viser" in page.text
        state = (await c.get(f"/api/trials/{tid}/viewer")).json()
        assert state == {
            "live": False,
            "closing": False,
            "clients": 0,
            "recording": None,
            "websocket_path": None,
            "replay_path": None,
        }
        assert (await c.get(f"/api/trials/{tid}/scene.viser")).status_code == 404
        bad = await api.client.get(f"/viewer/recordings/{tid}.viser", params={"ticket": "1.1.9999999999.x"})
        assert bad.status_code == 403
    finally:
        await c.aclose()


@pytest.mark.parametrize(
    "target", ["//evil.example/x", "/\\evil.example", "/\t/evil.example", "https://evil.example", "/%0a/x y"]
)
@ONLY_SQLITE
async def test_login_next_never_leaves_the_site(api: Api, target: str) -> None:
    r = await api.client.get("/login", params={"next": target})
    assert 'data-next="/trials"' in r.text
    assert (
        r.headers["x-frame-options"] == "SAMEORIGIN"
        and "frame-ancestors 'self'" in r.headers["content-security-policy"]
    )


@ONLY_SQLITE
async def test_a_form_login_without_script_never_puts_the_password_in_a_url(api: Api) -> None:
    page = (await api.client.get("/login")).text
    assert 'method="post" action="/login"' in page
    r = await api.client.post("/login", data={"username": "admin", "password": "x"})
    assert r.status_code == 400 and "needs JavaScript" in r.text


@ONLY_SQLITE
async def test_empty_filters_mean_any(api: Api) -> None:
    await _add_trials(api, 3)
    c = await _cookie_client(api, "viewer")
    try:
        r = await c.get("/trials", params={"status": "", "tier": "", "policy": "", "perception": "", "backend": ""})
        assert r.status_code == 200 and "3 trials" in r.text
        assert "3 trials" in (await c.get("/trials", params={"tier": "1"})).text
        assert "0 trials" in (await c.get("/trials", params={"tier": "2"})).text
        assert "3 trials" in (await c.get("/trials", params={"tier": "nonsense"})).text  # ignored, not a 500
    finally:
        await c.aclose()


@ONLY_SQLITE
async def test_a_background_refresh_after_the_session_ends_is_sent_to_the_login(api: Api) -> None:
    r = await api.client.get("/trials", params={"page": 2}, headers={"HX-Request": "true"})
    assert r.status_code == 401 and r.headers["hx-redirect"] == "/login?next=%2Ftrials%3Fpage%3D2"


@ONLY_SQLITE
async def test_the_viewer_page_is_sandboxed_and_only_points_at_this_service(api: Api) -> None:
    c = await _cookie_client(api, "viewer")
    try:
        own = await c.get("/viewer/", params={"websocket": "ws://testserver/viewer/ws/3?ticket=x"})
        assert own.status_code == 200
        csp = own.headers["content-security-policy"]
        assert "sandbox allow-scripts" in csp and "allow-same-origin" not in csp and "frame-ancestors 'self'" in csp
        assert "connect-src ws://testserver" in csp
        replay = await c.get(
            "/viewer/", params={"playbackPath": "http://testserver/viewer/recordings/3.viser?ticket=x"}
        )
        assert replay.status_code == 200
        for key, bad in (
            ("websocket", "wss://evil.example/"),
            ("websocket", "ws://testserver/api/trials"),
            ("playbackPath", "https://evil.example/x.viser"),
            ("playbackPath", "/static/x.viser"),
        ):
            r = await c.get("/viewer/", params={key: bad})
            assert r.status_code == 400 and key in r.json()["detail"], (key, bad)
    finally:
        await c.aclose()


PUBLIC_PAGES = {("GET", "/login"), ("POST", "/login")}


@ONLY_SQLITE
async def test_every_page_outside_the_api_needs_a_sign_in(api: Api) -> None:
    """The routes the OpenAPI matrix does not see (the dashboard's pages, the viewer page and its recordings):
    signed out, each one redirects to the login or refuses; only the login is public (and the static CSS/JS)."""
    from fastapi.routing import APIRoute

    from server.api.routes import pages, viewer

    seen = set()
    for route in [*pages.router.routes, *viewer.pages.routes]:
        if not isinstance(route, APIRoute):
            continue  # the websocket relay: tests/api/test_viewer_relay.py
        for method in route.methods - {"HEAD"}:
            seen.add((method, route.path))
            if (method, route.path) in PUBLIC_PAGES:
                continue
            path = route.path.replace("{trial_id}", "1")
            r = await api.client.request(method, path)
            assert r.status_code in (303, 401, 403), (method, path, r.status_code)
            if r.status_code == 303:
                assert r.headers["location"].startswith(("/login", "/trials")), (method, path)
    assert {
        ("GET", "/trials"),
        ("GET", "/trials/new"),
        ("GET", "/metrics"),
        ("GET", "/viewer/"),
        ("GET", "/viewer/recordings/{trial_id}.viser"),
    } <= seen


async def test_the_launch_page_names_the_attached_robot(api: Api, tmp_path) -> None:
    from server.api.routes.pages import attached_robot

    op = await _cookie_client(api, "operator")
    try:
        page = await op.get("/trials/new")
        assert page.status_code == 200 and "No robot is attached" in page.text
    finally:
        await op.aclose()
    lab = tmp_path / "lab.toml"
    lab.write_text('[yumi]\nhost = "10.0.0.5"\n[phoxi]\ndevice_id = "PHOXI-7"\n[calibration]\nfile = "cal.json"\n')
    assert attached_robot(lab) == "Robot: the YuMi at http://10.0.0.5:80 and the PhoXi PHOXI-7 (lab.toml)."
    lab.write_text("[yumi]\n")
    assert "[yumi] host is missing" in attached_robot(lab)


@ONLY_SQLITE
async def test_health_names_the_attached_robot_and_camera(tmp_path, db_url) -> None:
    lab = tmp_path / "lab.toml"
    lab.write_text('[yumi]\nhost = "10.0.0.5"\n[phoxi]\ndevice_id = "PHOXI-7"\n[calibration]\nfile = "cal.json"\n')
    async with running_app(tmp_path / "d", db_url, run_jobs=False, robot_config=lab) as (_app, c):
        await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        robot = (await c.get("/api/health")).json()["backend"]["robot"]
    assert robot == {"yumi": "http://10.0.0.5:80", "phoxi": "PHOXI-7", "phoxi_backend": "genicam", "config": "lab.toml"}
    async with running_app(tmp_path / "e", db_url, run_jobs=False) as (_app, c):
        await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        assert (await c.get("/api/health")).json()["backend"]["robot"] is None
