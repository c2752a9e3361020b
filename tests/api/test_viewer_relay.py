"""The relay to a trial's live viser server: who may connect (a ticket for this trial whose credential is still
valid, or a same-site session cookie), the viser subprotocol passed through, and an open relay ended when its
credential is revoked. Starlette's TestClient speaks the websocket protocol to the real app."""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path
from urllib.parse import unquote

import pytest
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from server.api.routes import viewer
from server.app import create_app
from server.config import Settings
from server.viz.live import VizHub
from tests.helpers.api import ADMIN_PASSWORD
from tests.helpers.db import ONLY_SQLITE
from tests.helpers.viser_client import CAMERA, SUBPROTOCOL

pytestmark = ONLY_SQLITE  # the relay does not depend on the database


@pytest.fixture
def client(tmp_path: Path, db_url: str, monkeypatch):
    monkeypatch.setattr(viewer, "RECHECK_S", 0.3)
    app = create_app(
        Settings(data_dir=tmp_path / "data", database_url=db_url, admin_password=ADMIN_PASSWORD, run_jobs=False),
        announce=lambda _m: None,
    )
    with TestClient(app, base_url="http://testserver") as c:
        hub = VizHub()
        app.state.services.viz = hub
        r = c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        csrf = {"X-CSRF-Token": r.json()["csrf_token"]}
        for _ in range(2):
            assert c.post("/api/trials", json={"tier": 0, "seed": 1}, headers=csrf).status_code == 201
        hub.open(1)
        c.csrf = csrf
        yield c
        hub.close_all()


def _ticket(c: TestClient, trial_id: int) -> str:
    path = c.get(f"/api/trials/{trial_id}/viewer").json()["websocket_path"]
    return unquote(path.split("ticket=", 1)[1])


def _refused(c: TestClient, url: str, code: int, **kw) -> None:
    with pytest.raises(WebSocketDisconnect) as e, c.websocket_connect(url, subprotocols=[SUBPROTOCOL], **kw) as ws:
        ws.receive_bytes()  # not reached: the handshake itself is refused
    assert e.value.code == code


def test_a_ticket_for_this_trial_connects_with_the_viser_subprotocol(client: TestClient) -> None:
    ticket = _ticket(client, 1)
    with client.websocket_connect(f"/viewer/ws/1?ticket={ticket}", subprotocols=[SUBPROTOCOL]) as ws:
        assert ws.accepted_subprotocol == SUBPROTOCOL
        ws.send_bytes(CAMERA)
        first = ws.receive_bytes()  # the scene viser holds for a new client
        assert len(first) > 0
        deadline = time.monotonic() + 10
        while client.app.state.services.viz.clients(1) < 1:
            assert time.monotonic() < deadline
            time.sleep(0.05)


def test_strangers_and_wrong_tickets_are_refused(client: TestClient) -> None:
    anonymous = TestClient(client.app, base_url="http://testserver")
    _refused(anonymous, "/viewer/ws/1", 4401)
    _refused(anonymous, "/viewer/ws/1?ticket=s1.1.99999999999.AAAAAAAAAAAAAAAAAAAAAAAA", 4401)
    _refused(anonymous, f"/viewer/ws/2?ticket={_ticket(client, 1)}", 4401)  # trial 1's ticket on trial 2
    _refused(client, "/viewer/ws/1", 4403, headers={"Origin": "https://evil.example"})  # cookie, foreign page
    _refused(client, "/viewer/ws/2", 4404)  # signed in, but trial 2 has no live view


def test_logging_out_ends_tickets_and_open_relays(client: TestClient) -> None:
    ticket = _ticket(client, 1)
    with client.websocket_connect(f"/viewer/ws/1?ticket={ticket}", subprotocols=[SUBPROTOCOL]) as ws:
        ws.send_bytes(CAMERA)
        ws.receive_bytes()
        assert client.post("/api/auth/logout", headers=client.csrf).status_code == 204
        with pytest.raises(WebSocketDisconnect):
            for _ in range(10_000):  # the relay ends within its re-check period
                ws.receive_bytes()
    _refused(TestClient(client.app, base_url="http://testserver"), f"/viewer/ws/1?ticket={ticket}", 4401)


def test_an_open_relay_outlives_its_short_ticket_but_a_late_connect_is_refused(client: TestClient) -> None:
    svc = client.app.state.services
    svc.tickets.ttl_s = 3.0  # minutes in service (viewer_ticket_ttl_s); seconds here
    ticket = _ticket(client, 1)
    with client.websocket_connect(f"/viewer/ws/1?ticket={ticket}", subprotocols=[SUBPROTOCOL]) as ws:
        ws.send_bytes(CAMERA)
        ws.receive_bytes()
        time.sleep(3.5)  # the ticket expired; the relay re-checked its credential (every 0.3 s) and stays
        ws.send_bytes(CAMERA)
        assert svc.viz.clients(1) == 1
    _refused(TestClient(client.app, base_url="http://testserver"), f"/viewer/ws/1?ticket={ticket}", 4401)


def test_the_service_default_ticket_life_is_minutes(client: TestClient) -> None:
    assert 60 <= Settings().viewer_ticket_ttl_s <= 600
    assert client.app.state.services.tickets.ttl_s == Settings().viewer_ticket_ttl_s


async def test_a_browser_closing_the_view_is_not_an_error(tmp_path: Path, db_url: str, caplog) -> None:
    """Under real uvicorn: the browser goes away, the relay ends, and nothing is logged above debug."""
    import httpx
    import websockets
    from asgi_lifespan import LifespanManager

    from server.robot.loopback import serve

    app = create_app(
        Settings(data_dir=tmp_path / "data", database_url=db_url, admin_password=ADMIN_PASSWORD, run_jobs=False),
        announce=lambda _m: None,
    )
    caplog.set_level(logging.INFO)
    async with LifespanManager(app) as mgr, serve(mgr.app) as url:
        uv = logging.getLogger("uvicorn")  # uvicorn's loggers do not propagate to the root, where caplog listens
        uv.addHandler(caplog.handler)
        hub = VizHub()
        app.state.services.viz = hub
        try:
            async with httpx.AsyncClient(base_url=url) as c:
                r = await c.post("/api/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
                h = {"X-CSRF-Token": r.json()["csrf_token"]}
                assert (await c.post("/api/trials", json={"tier": 0, "seed": 1}, headers=h)).status_code == 201
                hub.open(1)
                path = (await c.get("/api/trials/1/viewer")).json()["websocket_path"]
            for _ in range(3):
                ws = await websockets.connect(url.replace("http", "ws") + path, subprotocols=[SUBPROTOCOL])
                await ws.send(CAMERA)
                await ws.recv()
                await ws.close()
            await asyncio.sleep(1.0)
        finally:
            hub.close_all()
            uv.removeHandler(caplog.handler)
    bad = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert not bad, [f"{r.name}: {r.getMessage()}" for r in bad]
