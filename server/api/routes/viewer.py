"""The 3-D view behind the service's login: viser's client page, the websocket relay to a running trial's viser
server on loopback, the view's state, and a finished trial's ``.viser`` recording."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import re
from pathlib import Path
from urllib.parse import quote, urlsplit

import viser
import websockets
from fastapi import APIRouter, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from pydantic import BaseModel
from sqlalchemy import select
from starlette.requests import HTTPConnection
from websockets.asyncio.client import connect

from server.api.deps import Db, IdPath, Principal, Viewer, optional_principal, principal, same_origin, services
from server.api.routes.pages import DASHBOARD
from server.api.trial_views import get_trial
from server.api.viewer_tickets import Ticket
from server.db.base import utcnow
from server.db.models import ApiToken, Trial, User, UserSession
from server.viz.relay import MAX_MESSAGE_BYTES, allowed

CLIENT_PAGE = Path(viser.__file__).parent / "client" / "build" / "index.html"
SUBPROTOCOL = f"viser-v{viser.__version__}"
RECHECK_S = 15.0  # an open relay re-checks its credential this often
# Stand-ins the sandboxed page needs before viser's own script runs (see the file)
SANDBOX_SHIMS = DASHBOARD / "static" / "viewer-sandbox.js"

# what a send or close raises once the other side has gone (uvicorn's ClientDisconnected is an OSError)
_GONE = (WebSocketDisconnect, websockets.ConnectionClosed, RuntimeError, OSError)
log = logging.getLogger("sgtm.viewer")

router = APIRouter(tags=["viewer"])
pages = APIRouter(include_in_schema=False)


class ViewerOut(BaseModel):
    live: bool  # the trial is running here with a live 3-D view
    closing: bool  # the trial has ended and its recording is being written
    clients: int  # browsers connected to it now
    recording: str | None  # the finished trial's .viser file (cookie or token auth: for downloads)
    # For the sandboxed viewer page, which has no cookies: paths carrying a ticket for this credential and trial
    websocket_path: str | None
    replay_path: str | None


def _issue(svc, p: Principal, trial_id: int) -> str:
    kind, cred = ("t", p.token_id) if p.via == "token" else ("s", p.session_id)
    return quote(svc.tickets.issue(kind, cred or 0, trial_id))


@router.get(
    "/trials/{trial_id}/viewer",
    response_model=ViewerOut,
    summary="The trial's 3-D view: live or recorded, with ticketed paths for the viewer page",
)
async def viewer_state(trial_id: IdPath, request: Request, p: Viewer, s: Db) -> ViewerOut:
    trial = await get_trial(s, trial_id)
    svc = services(request)
    local = svc.viz is not None and svc.viz.port(trial_id) is not None
    elsewhere = (trial.viewer or {}).get("state")  # the view of a trial another process runs
    live = local or (elsewhere == "live" and upstream_of(svc, trial_id, trial.viewer) is not None)
    closing = (svc.viz is not None and svc.viz.closing(trial_id)) or (not local and elsewhere == "closing")
    has_rec = _recording(request, trial_id).is_file()
    ticket = _issue(svc, p, trial_id)
    return ViewerOut(
        live=live,
        closing=closing,
        clients=svc.viz.clients(trial_id) if local and svc.viz is not None else 0,  # not counted elsewhere
        recording=f"/api/trials/{trial_id}/scene.viser" if has_rec else None,
        websocket_path=f"/viewer/ws/{trial_id}?ticket={ticket}" if live else None,
        replay_path=f"/viewer/recordings/{trial_id}.viser?ticket={ticket}" if has_rec else None,
    )


@router.get(
    "/trials/{trial_id}/scene.viser",
    response_class=FileResponse,
    summary="The finished trial's 3-D recording (replay it at /viewer/?playbackPath=…)",
    responses={200: {"content": {"application/octet-stream": {}}}},
)
async def recording(trial_id: IdPath, request: Request, p: Viewer, s: Db) -> FileResponse:
    await get_trial(s, trial_id)
    path = _recording(request, trial_id)
    if not path.is_file():
        raise HTTPException(
            404, f"trial {trial_id} has no 3-D recording (it is not finished, or ran without the viewer)"
        )
    return FileResponse(path, media_type="application/octet-stream", filename=f"trial{trial_id}.viser")


def _recording(request: Request, trial_id: int) -> Path:
    return services(request).settings.trials_dir / str(trial_id) / "scene.viser"


async def _ticket_valid(conn: HTTPConnection, trial_id: int, ticket: str | None) -> Ticket | None:
    """The ticket, if it is genuine, for this trial, unexpired, and its session or token still valid (not logged
    out, revoked or expired) with an active user; else None."""
    t = services(conn).tickets.check(ticket, trial_id)  # type: ignore[arg-type]
    return t if t is not None and await _credential_live(conn, t) else None


async def _credential_live(conn: HTTPConnection, t: Ticket) -> bool:
    """Whether the session or token a ticket was issued to is still valid, with an active user. An open relay
    asks this, not the ticket's short life, which bounds only when a connection may start."""
    svc = services(conn)  # type: ignore[arg-type]
    now = utcnow()
    async with svc.sm() as s:
        cred = await s.get(UserSession if t.kind == "s" else ApiToken, t.credential_id)
        if cred is None or cred.revoked_at is not None or (cred.expires_at is not None and cred.expires_at <= now):
            return False
        user = await s.get(User, cred.user_id)
        return user is not None and user.active


@pages.get("/viewer/recordings/{trial_id}.viser")
async def ticketed_recording(trial_id: IdPath, request: Request) -> Response:
    """The recording for the sandboxed viewer page (no cookies there, so a ticket; any origin, as the sandboxed
    page's origin is opaque)."""
    if not await _ticket_valid(request, trial_id, request.query_params.get("ticket")):
        raise HTTPException(403, "invalid or expired viewer ticket: reload the trial page")
    path = _recording(request, trial_id)
    if not path.is_file():
        raise HTTPException(404, f"trial {trial_id} has no 3-D recording")
    return FileResponse(
        path,
        media_type="application/octet-stream",
        headers={"Access-Control-Allow-Origin": "*", "Cache-Control": "private, max-age=60"},
    )


def _own_viewer_url(value: str, host: str, kind: str) -> bool:
    """Whether a viewer page parameter points at this service's own relay (``ws``) or recordings (``replay``)."""
    u = urlsplit(value)
    if kind == "ws":
        return (
            u.scheme in ("ws", "wss") and u.netloc == host and re.fullmatch(r"/viewer/ws/\d{1,10}", u.path) is not None
        )
    return (
        u.scheme in ("http", "https", "")
        and u.netloc in (host, "")
        and re.fullmatch(r"/viewer/recordings/\d{1,10}\.viser", u.path) is not None
    )


@pages.get("/viewer/")
async def client_page(request: Request) -> Response:
    """viser's client, sandboxed by its own headers too (an opaque origin even when opened on its own), and only
    for this service's relay or recordings: it can never be pointed at another server."""
    if await optional_principal(request) is None:
        return RedirectResponse("/login", status_code=303)
    host = request.headers.get("host", "")
    params = request.query_params
    for key, kind in (("websocket", "ws"), ("playbackPath", "replay")):
        if key in params and not _own_viewer_url(params[key], host, kind):
            raise HTTPException(400, f"{key}: the viewer connects only to this service's own 3-D views")
    csp = (
        f"sandbox allow-scripts; frame-ancestors 'self'; connect-src ws://{host} wss://{host} http://{host} "
        f"https://{host} blob: data:"
    )
    return HTMLResponse(
        _client_html(), headers={"Cache-Control": "private, max-age=3600", "Content-Security-Policy": csp}
    )


@functools.cache
def _client_html() -> str:
    html = CLIENT_PAGE.read_text(encoding="utf-8")
    head = html.index("<head>") + len("<head>")
    return html[:head] + f"<script>{SANDBOX_SHIMS.read_text(encoding='utf-8')}</script>" + html[head:]


def upstream_of(svc, trial_id: int, viewer: dict | None) -> str | None:
    """The viser server to relay to: this process's own, else the live one a worker recorded on the trial."""
    port = svc.viz.port(trial_id) if svc.viz is not None else None
    if port is not None:
        return f"ws://127.0.0.1:{port}"
    if viewer and viewer.get("state") == "live" and isinstance(viewer.get("url"), str):
        url: str = viewer["url"]
        return url if url.startswith("ws://") else None
    return None


@pages.websocket("/viewer/ws/{trial_id}")
async def relay(ws: WebSocket, trial_id: IdPath) -> None:
    """Pump frames between the browser and the trial's viser server. Signed-in users only: a viewer ticket for
    this trial (the sandboxed viewer page), or a session cookie from a page of this site. The browser's viser
    subprotocol is passed on (viser refuses a client of another version)."""
    ticket = ws.query_params.get("ticket")
    checked: Ticket | None = None
    if ticket is not None:
        checked = await _ticket_valid(ws, trial_id, ticket)
        if checked is None:
            await ws.close(code=4401, reason="invalid or expired viewer ticket")
            return
    else:
        try:
            await principal(ws, None)  # type: ignore[arg-type]  # a WebSocket carries cookies as a Request does
        except HTTPException:
            await ws.close(code=4401, reason="not signed in")
            return
        if not same_origin(ws):  # cookies ride along on cross-site sockets: refuse them
            await ws.close(code=4403, reason="cross-origin viewer connections are refused")
            return
    svc = services(ws)  # type: ignore[arg-type]
    async with svc.sm() as s:
        where = await s.scalar(select(Trial.viewer).where(Trial.id == trial_id))
    target = upstream_of(svc, trial_id, where)
    if target is None:
        await ws.close(code=4404, reason=f"trial {trial_id} has no live 3-D view")
        return
    offered = [p for p in ws.scope.get("subprotocols", []) if p.startswith("viser-v")] or [SUBPROTOCOL]
    try:
        upstream = await connect(
            target,
            subprotocols=offered,
            max_size=MAX_MESSAGE_BYTES,
            compression=None,
            open_timeout=10,
        )
    except (OSError, websockets.InvalidHandshake, TimeoutError):
        await ws.close(code=1011, reason="the 3-D view is not answering")
        return
    await ws.accept(subprotocol=upstream.subprotocol)

    async def to_viser() -> None:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            data = msg.get("bytes")
            if data is not None and allowed(data):
                await upstream.send(data)

    async def to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)

    async def still_allowed() -> None:
        """End the relay once its credential is gone (logout, revoked token, disabled user)."""
        while True:
            await asyncio.sleep(RECHECK_S)
            if checked is not None:
                if not await _credential_live(ws, checked):
                    return
            else:
                try:
                    await principal(ws, None)  # type: ignore[arg-type]
                except HTTPException:
                    return

    async with upstream:
        tasks = [
            asyncio.create_task(to_viser()),
            asyncio.create_task(to_browser()),
            asyncio.create_task(still_allowed()),
        ]
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()
            for t in tasks:
                # a browser or viser going away mid-send is how relays end, not an error
                with contextlib.suppress(asyncio.CancelledError, *_GONE):
                    await t
    if tasks[0] in done:
        log.debug("viewer relay for trial %d: the browser closed it", trial_id)
        return  # the browser closed the socket: nothing to close
    try:
        await ws.close()
    except _GONE:
        log.debug("viewer relay for trial %d: the browser left before the close", trial_id)
