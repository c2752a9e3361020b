"""A fake IRC5 controller that speaks RWS 1.0 on loopback, for the drivers' tests and the hardware-in-the-loop run.

It keeps the protocol honest where a driver can get it wrong: Digest auth (MD5, ``qop=auth``) with the session
cookies, JSON (``json=1``) or XHTML replies in RWS's shapes, 204 for actions, form-encoded writes, mastership, the
panel, RAPID execution, symbols, modules, the file service, IO and the event log. Faults are injected through
``FakeRwsController`` methods; ``requests`` records what the driver sent.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import re
import secrets
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol
from urllib.parse import parse_qs

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from server.robot.yumi.literals import JointTarget, format_value, parse_value
from server.robot.yumi.rws import RWS_REALM

SESSION_COOKIE = "-http-session-"
SUBPROTOCOL = "robapi2_subscription"
ABBCX_COOKIE = "ABBCX"
# Data a module declares (CONST cannot be written): TASK or not, PERS or VAR, name, initial literal if any. A plain
# PERS is one variable for every task that declares it; TASK PERS and VAR are per task.
_DECLARATION = re.compile(r"^\s*(TASK\s+)?(PERS|VAR)\s+\w+\s+(\w+)\s*(?:\{\d+\})?\s*(?::=\s*([^;]+))?;", re.MULTILINE)
_DIGEST_FIELD = re.compile(r'(\w+)=(?:"([^"]*)"|([^,\s]*))')
# RWS status codes the fake answers with (negative, as the controller's are)
CODE_NOT_MASTER = -1073445859
CODE_MASTER_HELD = -1073445858
CODE_NOT_ALLOWED = -1073442817
CODE_NOT_FOUND = -1073442806


def _md5(text: str) -> str:
    return hashlib.md5(text.encode()).hexdigest()


@dataclass
class RecordedRequest:
    method: str
    path: str
    query: dict[str, str]
    form: dict[str, str]


@dataclass
class ControllerState:
    """What the fake controller holds: panel, RAPID, symbols, files, IO and the event log."""

    ctrlstate: str = "motoron"
    opmode: str = "AUTO"
    execution: str = "running"
    rwversion: str = "6.08.01.00"
    system_name: str = "YuMi-fake"
    speed_ratio: int = 100
    symbols: dict[tuple[str, str, str], str] = field(default_factory=dict)
    modules: dict[str, set[str]] = field(default_factory=lambda: {"T_ROB_L": set(), "T_ROB_R": set()})
    files: dict[str, bytes] = field(default_factory=dict)
    signals: dict[str, str] = field(default_factory=dict)
    joints: dict[str, JointTarget] = field(default_factory=dict)
    elog: list[dict[str, Any]] = field(default_factory=list)
    master: str | None = None  # the session holding mastership; "other" when another client holds it


class FakeRwsController:
    """The fake controller. ``app`` is its ASGI application; serve it with ``loopback.serve``."""

    def __init__(self, user: str = "Default User", password: str = "robotics") -> None:
        self.user = user
        self.password = password
        self.state = ControllerState()
        self.requests: list[RecordedRequest] = []
        self.challenges = 0  # 401s with a fresh Digest challenge
        self.logouts = 0
        self._nonces: dict[str, int] = {}  # nonce -> highest nc seen
        self._sessions: set[str] = set()
        self._fail_503 = 0
        self.delay_s = 0.0
        self._subscriptions: dict[str, tuple[list[str], asyncio.Queue[str]]] = {}
        self._shared: set[tuple[str, str]] = set()  # (module, name) of plain PERS data
        self._sockets: dict[str, WebSocket] = {}
        self.subscriptions_made = 0
        self.on_symbol_write: list[Callable[[str, str, str, str], None]] = []
        self.on_rapid_stop: list[Callable[[], None]] = []
        self.app = Starlette(
            routes=[
                Route("/logout", self._logout, methods=["GET"]),
                Route("/rw/system", self._system, methods=["GET"]),
                Route("/rw/panel/ctrlstate", self._ctrlstate, methods=["GET", "POST"]),
                Route("/rw/panel/opmode", self._opmode, methods=["GET"]),
                Route("/rw/rapid/execution", self._execution, methods=["GET", "POST"]),
                Route("/rw/rapid/tasks", self._tasks, methods=["GET"]),
                Route("/rw/rapid/tasks/{task}", self._task, methods=["POST"]),
                Route("/rw/rapid/symbol/data/RAPID/{task}/{module}/{name}", self._symbol, methods=["GET", "POST"]),
                Route("/rw/motionsystem/mechunits/{mu}/jointtarget", self._jointtarget, methods=["GET"]),
                Route("/rw/iosystem/signals/{name:path}", self._signal, methods=["GET", "POST"]),
                Route("/rw/elog/{domain:int}", self._elog, methods=["GET"]),
                Route("/rw/mastership", self._mastership, methods=["POST"]),
                Route("/fileservice/{path:path}", self._file, methods=["GET", "PUT", "DELETE"]),
                Route("/subscription", self._subscribe, methods=["POST"]),
                Route("/subscription/{sid}", self._unsubscribe, methods=["DELETE"]),
                WebSocketRoute("/poll/{sid}", self._poll),
            ]
        )
        self.app.add_middleware(_AuthMiddleware, controller=self)

    def _notify(self, resource: str, kind: str, values: dict[str, str]) -> None:
        for resources, queue in self._subscriptions.values():
            if resource in resources:
                queue.put_nowait(_event(resource, kind, values))

    def set_symbol(self, task: str, module: str, name: str, literal: str) -> None:
        """Change a RAPID variable as RAPID itself would (a plain PERS in every task that declares it), notifying
        its subscribers."""
        tasks = [task]
        if (module, name) in self._shared:
            tasks = [t for (t, m, n) in self.state.symbols if (m, n) == (module, name)] or [task]
        for t in tasks:
            self.state.symbols[(t, module, name)] = literal
            self._notify(f"/rw/rapid/symbol/data/RAPID/{t}/{module}/{name};value", "rap-value-ev", {"value": literal})

    def set_ctrlstate(self, state: str) -> None:
        self.state.ctrlstate = state
        self._notify("/rw/panel/ctrlstate", "pnl-ctrlstate-ev", {"ctrlstate": state})

    def set_execution(self, state: str) -> None:
        self.state.execution = state
        self._notify("/rw/rapid/execution;ctrlexecstate", "rap-ctrlexecstate-ev", {"ctrlexecstate": state})

    async def drop_websockets(self) -> None:
        """Close every subscription socket from the controller's side, as a network blip would."""
        for ws in list(self._sockets.values()):
            with contextlib.suppress(RuntimeError):
                await ws.close(code=1011)
        self._sockets.clear()

    # ------------------------------------------------------------------ fault injection
    def fail_with_503(self, n: int) -> None:
        """Answer the next ``n`` requests with 503 (the controller's session or request queue is full)."""
        self._fail_503 = n

    def expire_sessions(self) -> None:
        """Forget every session and nonce, as a controller does after its session timeout."""
        self._sessions.clear()
        self._nonces.clear()

    def emergency_stop(self) -> None:
        self.set_ctrlstate("emergencystop")
        self.set_execution("stopped")
        self.add_elog(10013, "Emergency stop state", msgtype=2)

    def guard_stop(self) -> None:
        """A safety guard opened (a light curtain, a door): motors off until it is reset at the robot."""
        self.set_ctrlstate("guardstop")
        self.set_execution("stopped")
        self.add_elog(20205, "Auto stop open", msgtype=2)

    def hold_mastership_elsewhere(self) -> None:
        self.state.master = "other"

    def add_elog(self, code: int, title: str, msgtype: int = 3, desc: str = "") -> int:
        seq = (self.state.elog[-1]["seq"] + 1) if self.state.elog else 1
        self.state.elog.append({"seq": seq, "code": code, "title": title, "msgtype": msgtype, "desc": desc})
        return seq

    # ------------------------------------------------------------------ auth
    def _challenge(self, stale: bool = False) -> Response:
        self.challenges += 1
        nonce = secrets.token_hex(16)
        self._nonces[nonce] = 0
        header = (
            f'Digest realm="{RWS_REALM}", domain="/", qop="auth", nonce="{nonce}", opaque="799d5", '
            f'algorithm="MD5", stale="{"TRUE" if stale else "FALSE"}"'
        )
        return JSONResponse({"msg": "authentication required"}, status_code=401, headers={"WWW-Authenticate": header})

    def _digest_ok(self, request: Request) -> bool | None:
        """True for a valid Digest response, False for a wrong one, None when stale (unknown nonce) or absent."""
        header = request.headers.get("authorization", "")
        if not header.lower().startswith("digest "):
            return None
        f = {k: a or b for k, a, b in _DIGEST_FIELD.findall(header[7:])}
        nonce = f.get("nonce", "")
        if nonce not in self._nonces:
            return None
        try:
            nc = int(f.get("nc", "0"), 16)
        except ValueError:
            return False
        raw = request.scope.get("raw_path", request.url.path.encode()).decode()
        query = request.scope.get("query_string", b"").decode()
        target = raw + (f"?{query}" if query else "")
        if nc <= self._nonces[nonce] or f.get("username") != self.user or f.get("realm") != RWS_REALM:
            return False
        if f.get("uri") != target:
            return False
        ha1 = _md5(f"{self.user}:{RWS_REALM}:{self.password}")
        ha2 = _md5(f"{request.method}:{f.get('uri', '')}")
        expected = _md5(f"{ha1}:{nonce}:{f.get('nc', '')}:{f.get('cnonce', '')}:{f.get('qop', '')}:{ha2}")
        if not secrets.compare_digest(expected, f.get("response", "")):
            return False
        self._nonces[nonce] = nc
        return True

    async def authorize(self, request: Request) -> tuple[Response | None, str | None]:
        """(an error reply, or None) and the session the request belongs to (a new one after a handshake)."""
        if self.delay_s:
            await asyncio.sleep(self.delay_s)
        if self._fail_503 > 0:
            self._fail_503 -= 1
            return JSONResponse({"msg": "service unavailable"}, status_code=503), None
        session = request.cookies.get(SESSION_COOKIE)
        if session in self._sessions:
            return None, session
        ok = self._digest_ok(request)
        if ok is None:
            return self._challenge(stale=bool(request.headers.get("authorization"))), None
        if not ok:
            self.challenges += 1
            return JSONResponse({"msg": "wrong credentials"}, status_code=401), None
        session = secrets.token_hex(12)
        self._sessions.add(session)
        return None, session

    # ------------------------------------------------------------------ replies
    @staticmethod
    def _reply(request: Request, kind: str, items: list[dict[str, Any]]) -> Response:
        """RWS's envelope: JSON with ``json=1``, else XHTML (``<li class=kind><span class=key>``)."""
        if request.query_params.get("json") == "1":
            return JSONResponse({"_links": {"base": {"href": str(request.base_url)}}, "_embedded": {"_state": items}})
        lis = "".join(
            f'<li class="{it.get("_type", kind)}" title="{it.get("_title", "")}">'
            + "".join(f'<span class="{k}">{v}</span>' for k, v in it.items() if not k.startswith("_"))
            + "</li>"
            for it in items
        )
        html = f'<html xmlns="http://www.w3.org/1999/xhtml"><body><div class="state"><ul>{lis}</ul></div></body></html>'
        return Response(html, media_type="application/xhtml+xml")

    @staticmethod
    def _error(status: int, code: int, msg: str) -> Response:
        return JSONResponse({"_embedded": {"status": {"code": code}}, "msg": msg}, status_code=status)

    @staticmethod
    async def _form(request: Request) -> dict[str, str]:
        body = (await request.body()).decode()
        return {k: v[-1] for k, v in parse_qs(body).items()}

    def _record(self, request: Request, form: dict[str, str]) -> None:
        self.requests.append(RecordedRequest(request.method, request.url.path, dict(request.query_params), form))

    def _session(self, request: Request) -> str:
        return str(request.scope.get("rws_session", ""))

    def _may_write(self, request: Request) -> Response | None:
        """RAPID writes in AUTO take mastership implicitly, unless another client holds it."""
        if self.state.master not in (None, self._session(request)):
            return self._error(409, CODE_MASTER_HELD, "mastership is held by another client")
        return None

    # ------------------------------------------------------------------ endpoints
    async def _logout(self, request: Request) -> Response:
        self.logouts += 1
        self._sessions.discard(self._session(request))
        if self.state.master == self._session(request):
            self.state.master = None
        return Response(status_code=204)

    async def _system(self, request: Request) -> Response:
        self._record(request, {})
        s = self.state
        return self._reply(
            request, "sys-system", [{"_type": "sys-system", "rwversion": s.rwversion, "name": s.system_name}]
        )

    async def _ctrlstate(self, request: Request) -> Response:
        form = await self._form(request)
        self._record(request, form)
        if request.method == "POST":
            if request.query_params.get("action") != "setctrlstate":
                return self._error(400, CODE_NOT_ALLOWED, "unknown action")
            target = form.get("ctrl-state", "")
            if self.state.opmode != "AUTO" or self.state.ctrlstate in ("emergencystop", "guardstop"):
                return self._error(403, CODE_NOT_ALLOWED, f"cannot set {target} in {self.state.ctrlstate}")
            if target not in ("motoron", "motoroff"):
                return self._error(400, CODE_NOT_ALLOWED, f"bad ctrl-state {target!r}")
            self.set_ctrlstate(target)
            return Response(status_code=204)
        return self._reply(request, "pnl-ctrlstate", [{"_type": "pnl-ctrlstate", "ctrlstate": self.state.ctrlstate}])

    async def _opmode(self, request: Request) -> Response:
        self._record(request, {})
        return self._reply(request, "pnl-opmode", [{"_type": "pnl-opmode", "opmode": self.state.opmode}])

    async def _execution(self, request: Request) -> Response:
        form = await self._form(request)
        self._record(request, form)
        s = self.state
        if request.method == "GET":
            return self._reply(
                request, "rap-execution", [{"_type": "rap-execution", "ctrlexecstate": s.execution, "cycle": "forever"}]
            )
        action = request.query_params.get("action")
        if action == "start":
            if s.ctrlstate != "motoron":
                return self._error(403, CODE_NOT_ALLOWED, f"cannot start RAPID in {s.ctrlstate}")
            self.set_execution("running")
        elif action == "stop":
            self.set_execution("stopped")
            for hook in self.on_rapid_stop:
                hook()
        elif action == "resetpp":
            if s.execution == "running":
                return self._error(403, CODE_NOT_ALLOWED, "RAPID is running")
        else:
            return self._error(400, CODE_NOT_ALLOWED, f"unknown action {action!r}")
        return Response(status_code=204)

    async def _tasks(self, request: Request) -> Response:
        self._record(request, {})
        items = [
            {
                "_type": "rap-task-li",
                "_title": t,
                "name": t,
                "type": "normal",
                "taskstate": "linked",
                "excstate": "started" if self.state.execution == "running" else "stopped",
                "active": "On",
                "motiontask": "TRUE",
            }
            for t in self.state.modules
        ]
        return self._reply(request, "rap-task-li", items)

    async def _task(self, request: Request) -> Response:
        form = await self._form(request)
        self._record(request, form)
        task = request.path_params["task"]
        if task not in self.state.modules:
            return self._error(404, CODE_NOT_FOUND, f"no task {task}")
        refused = self._may_write(request)
        if refused is not None:
            return refused
        action = request.query_params.get("action")
        if action == "loadmod":
            if self.state.execution == "running":
                return self._error(403, CODE_NOT_ALLOWED, "RAPID must be stopped to load a module")
            path = form.get("modulepath", "").replace("$HOME/", "")
            text = self.state.files.get(path)
            if text is None:
                return self._error(404, CODE_NOT_FOUND, f"no file {form.get('modulepath')}")
            m = re.search(rb"^\s*MODULE\s+(\w+)", text, re.MULTILINE | re.IGNORECASE)
            if m is None:
                return self._error(400, CODE_NOT_ALLOWED, "not a RAPID module")
            name = m.group(1).decode()
            self.state.modules[task].add(name)
            for task_kw, kind, sym, literal in _DECLARATION.findall(text.decode()):
                shared = kind == "PERS" and not task_kw
                if shared:
                    self._shared.add((name, sym))
                    known = [v for (t, m, n), v in self.state.symbols.items() if (m, n) == (name, sym)]
                    if known:  # another task declared it first: one variable, its value kept
                        self.state.symbols[(task, name, sym)] = known[0]
                        continue
                self.state.symbols[(task, name, sym)] = literal.strip() or "0"
        elif action == "unloadmod":
            self.state.modules[task].discard(form.get("module", ""))
        else:
            return self._error(400, CODE_NOT_ALLOWED, f"unknown action {action!r}")
        return Response(status_code=204)

    async def _symbol(self, request: Request) -> Response:
        form = await self._form(request)
        self._record(request, form)
        p = request.path_params
        key = (p["task"], p["module"], p["name"])
        if key not in self.state.symbols:
            return self._error(400, CODE_NOT_FOUND, f"no symbol RAPID/{'/'.join(key)}")
        if request.method == "POST":
            refused = self._may_write(request)
            if refused is not None:
                return refused
            if request.query_params.get("action") != "set" or "value" not in form:
                return self._error(400, CODE_NOT_ALLOWED, "expected action=set with a value")
            self.set_symbol(*key, form["value"])
            for hook in self.on_symbol_write:
                hook(*key, form["value"])
            return Response(status_code=204)
        return self._reply(request, "rap-data", [{"_type": "rap-data", "value": self.state.symbols[key]}])

    async def _jointtarget(self, request: Request) -> Response:
        self._record(request, {})
        jt = self.state.joints.get(request.path_params["mu"])
        if jt is None:
            return self._error(404, CODE_NOT_FOUND, "no such mechanical unit")
        item: dict[str, Any] = {"_type": "ms-jointtarget"}
        item |= {f"rax_{i + 1}": f"{v:.6g}" for i, v in enumerate(jt.rax_deg)}
        item |= {f"eax_{c}": f"{v:.6g}" for c, v in zip("abcdef", jt.eax_deg, strict=True)}
        return self._reply(request, "ms-jointtarget", [item])

    async def _signal(self, request: Request) -> Response:
        form = await self._form(request)
        self._record(request, form)
        name = request.path_params["name"]
        if request.method == "POST":
            self.state.signals[name] = form.get("lvalue", "0")
            return Response(status_code=204)
        if name not in self.state.signals:
            return self._error(404, CODE_NOT_FOUND, f"no signal {name}")
        return self._reply(
            request, "ios-signal", [{"_type": "ios-signal", "name": name, "lvalue": self.state.signals[name]}]
        )

    async def _elog(self, request: Request) -> Response:
        self._record(request, {})
        d = request.path_params["domain"]
        items = [
            {
                "_type": "elog-message-li",
                "_title": f"/rw/elog/{d}/{e['seq']}",
                "msgtype": str(e["msgtype"]),
                "code": str(e["code"]),
                "tstamp": "",
                "title": e["title"],
                "desc": e["desc"],
            }
            for e in reversed(self.state.elog)  # lifo, as the controller lists them
        ]
        return self._reply(request, "elog-message-li", items)

    async def _mastership(self, request: Request) -> Response:
        self._record(request, {})
        action = request.query_params.get("action")
        me = self._session(request)
        if action == "request":
            if self.state.master not in (None, me):
                return self._error(409, CODE_MASTER_HELD, "mastership is held by another client")
            self.state.master = me
        elif action == "release":
            if self.state.master not in (None, me):
                return self._error(403, CODE_NOT_MASTER, "not the master")
            self.state.master = None
        else:
            return self._error(400, CODE_NOT_ALLOWED, f"unknown action {action!r}")
        return Response(status_code=204)

    async def _file(self, request: Request) -> Response:
        path = request.path_params["path"].replace("$HOME/", "")
        self._record(request, {})
        if request.method == "PUT":
            self.state.files[path] = await request.body()
            return Response(status_code=201)
        if path not in self.state.files:
            return self._error(404, CODE_NOT_FOUND, f"no file {path}")
        if request.method == "DELETE":
            del self.state.files[path]
            return Response(status_code=204)
        return Response(self.state.files[path], media_type="application/octet-stream")

    async def _subscribe(self, request: Request) -> Response:
        """``resources=1&1=<resource>&1-p=<priority>&...``: 201 with the ``ws://.../poll/<id>`` link."""
        raw = parse_qs((await request.body()).decode())
        self._record(request, {k: v[-1] for k, v in raw.items()})
        resources = [raw[n][-1] for n in raw.get("resources", []) if n in raw]
        if not resources:
            return self._error(400, CODE_NOT_ALLOWED, "no resources to subscribe to")
        sid = str(len(self._subscriptions) + 1)
        self._subscriptions[sid] = (resources, asyncio.Queue())
        self.subscriptions_made += 1
        host = request.headers.get("host", "127.0.0.1")
        html = (
            '<html xmlns="http://www.w3.org/1999/xhtml"><body><div class="state">'
            f'<a href="ws://{host}/poll/{sid}" rel="self"></a></div></body></html>'
        )
        return Response(
            html, status_code=201, media_type="application/xhtml+xml", headers={"Location": f"/subscription/{sid}"}
        )

    async def _unsubscribe(self, request: Request) -> Response:
        sid = request.path_params["sid"]
        self._subscriptions.pop(sid, None)
        ws = self._sockets.pop(sid, None)
        if ws is not None:
            with contextlib.suppress(RuntimeError):
                await ws.close()
        return Response(status_code=200)

    async def _poll(self, ws: WebSocket) -> None:
        sid = ws.path_params["sid"]
        if ws.cookies.get(SESSION_COOKIE) not in self._sessions or sid not in self._subscriptions:
            await ws.close(code=1008)
            return
        if SUBPROTOCOL not in ws.scope.get("subprotocols", []):
            await ws.close(code=1002)
            return
        await ws.accept(subprotocol=SUBPROTOCOL)
        self._sockets[sid] = ws
        queue = self._subscriptions[sid][1]

        async def push() -> None:
            while True:
                await ws.send_text(await queue.get())

        async def until_closed() -> None:
            with contextlib.suppress(WebSocketDisconnect):
                while True:
                    await ws.receive_text()

        jobs = [asyncio.create_task(push()), asyncio.create_task(until_closed())]
        try:
            await asyncio.wait(jobs, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for job in jobs:
                job.cancel()
            await asyncio.gather(*jobs, return_exceptions=True)
            if self._sockets.get(sid) is ws:
                del self._sockets[sid]


def _event(resource: str, kind: str, values: dict[str, str]) -> str:
    """An RWS 1.0 event document: one ``<li class="...-ev">`` with the resource's link and its values."""
    spans = "".join(f'<span class="{k}">{v}</span>' for k, v in values.items())
    return (
        '<?xml version="1.0" encoding="utf-8"?><html xmlns="http://www.w3.org/1999/xhtml"><head></head><body>'
        f'<div class="state"><ul><li class="{kind}"><a href="{resource}" rel="self"></a>{spans}</li></ul></div>'
        "</body></html>"
    )


class _AuthMiddleware:
    """Digest auth and the session cookies in front of every endpoint."""

    def __init__(self, app: Any, controller: FakeRwsController) -> None:
        self.app = app
        self.controller = controller

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request = Request(scope, receive)
        refused, session = await self.controller.authorize(request)
        if refused is not None:
            await refused(scope, receive, send)
            return
        scope["rws_session"] = session
        new = session != request.cookies.get(SESSION_COOKIE)

        async def send_with_cookies(message: dict[str, Any]) -> None:
            if new and message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers.append((b"set-cookie", f"{SESSION_COOKIE}={session}; Path=/".encode()))
                headers.append((b"set-cookie", f"{ABBCX_COOKIE}={secrets.token_hex(6)}; Path=/".encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_cookies)


class MotionDriver(Protocol):
    """What really moves when the emulated command server runs a command (the HIL simulator's world)."""

    async def move(
        self, task: str, targets: list[JointTarget], force_limit_n: float, sync: bool
    ) -> tuple[int, JointTarget]:
        """Run a trajectory; returns the error code (0, or 50204 for a motion-supervision stop) and the joints
        where the arm ended."""
        ...

    async def grip(self, task: str, command: int, width_mm: float, force_n: float) -> None: ...


@dataclass
class MotionFaults:
    """Faults the emulated command server injects into the next motion: after so many seconds of motion."""

    estop_after_s: float | None = None  # emergency stop: RAPID stops, nothing is acknowledged
    supervision_after_s: float | None = None  # motion supervision (elog 50204): the arm stops, the error is acked
    guardstop_after_s: float | None = None  # a guard stop: RAPID stops, nothing is acknowledged
    singularity_after_s: float | None = None  # "close to singularity" (elog 50026): the arm stops, the error is acked


class RapidServerEmulator:
    """The command server of ``rapid/sgtm_server.mod`` as the fake controller runs it: on a bump of ``cmd_seq`` it
    runs the mailbox's command (integrating a joint trajectory at its commanded speed), then acknowledges.

    ``time_scale`` 0 runs motions instantly; ``on_motion(task, targets, durations_s)`` sees every trajectory.
    """

    MODULE = "SGTM_Server"
    MECHUNITS: ClassVar[dict[str, str]] = {"T_ROB_L": "ROB_L", "T_ROB_R": "ROB_R"}

    def __init__(self, controller: FakeRwsController, time_scale: float = 1.0) -> None:
        self.controller = controller
        self.time_scale = time_scale
        self.faults = MotionFaults()
        self.driver: MotionDriver | None = None  # the hardware-in-the-loop world, else motions are only timed
        self.grips: dict[str, tuple[int, float, float]] = {}
        self.on_motion: list[Callable[[str, list[JointTarget], list[float]], None]] = []
        self.commands: list[tuple[str, int]] = []  # (task, cmd_kind) in the order they ran
        self._tasks: set[asyncio.Task[None]] = set()
        controller.on_symbol_write.append(self._on_write)
        controller.on_rapid_stop.append(self.cancel_motions)

    def cancel_motions(self) -> None:
        """RAPID stopped: motions in progress end where they are, unacknowledged."""
        for job in list(self._tasks):
            job.cancel()

    def _symbol(self, task: str, name: str) -> str:
        return self.controller.state.symbols[(task, self.MODULE, name)]

    def _set(self, task: str, name: str, literal: str) -> None:
        self.controller.set_symbol(task, self.MODULE, name, literal)

    def _on_write(self, task: str, module: str, name: str, value: str) -> None:
        if module != self.MODULE or name != "cmd_seq":
            return
        s = self.controller.state
        if s.execution != "running" or s.ctrlstate != "motoron":
            return  # RAPID is not running: the command waits, unacknowledged
        job = asyncio.get_running_loop().create_task(self._run(task, value))
        self._tasks.add(job)
        job.add_done_callback(self._tasks.discard)

    async def _run(self, task: str, seq: str) -> None:
        kind = int(float(self._symbol(task, "cmd_kind")))
        self.commands.append((task, kind))
        err: int | None = 0
        if kind in (1, 2):
            err = await self._move(task)
            if err is None:
                return  # stopped by the emergency stop: no acknowledgement
        elif kind == 3:
            grip = (
                int(float(self._symbol(task, "grip_cmd"))),
                float(self._symbol(task, "grip_mm")),
                float(self._symbol(task, "grip_force")),
            )
            self.grips[task] = grip
            if self.driver is not None:
                await self.driver.grip(task, *grip)
            else:
                await asyncio.sleep(0.2 * self.time_scale)
        else:
            err = -1
        self._set(task, "err_code", str(err or 0))
        self._set(task, "ack_seq", seq)

    async def _move(self, task: str) -> int | None:
        n = int(float(self._symbol(task, "n_pts")))
        raw = parse_value(self._symbol(task, "traj"))
        speeds = parse_value(self._symbol(task, "spd"))
        if not isinstance(raw, list) or not isinstance(speeds, list) or len(raw) < n or len(speeds) < n:
            return -1
        targets = [JointTarget.parse(format_value(t)) for t in raw[:n]]
        mu = self.MECHUNITS[task]
        current = self.controller.state.joints.get(mu, targets[0])
        durations = []
        for k, t in enumerate(targets):
            spd = speeds[k]
            deg_s = float(spd[1]) if isinstance(spd, list) and isinstance(spd[1], float) else 0.0
            delta = max(
                abs(a - b)
                for a, b in zip(t.rax_deg + t.eax_deg[:1], current.rax_deg + current.eax_deg[:1], strict=True)
            )
            durations.append(delta / deg_s if deg_s > 0 else 0.0)
            current = t
        for hook in self.on_motion:
            hook(task, targets, durations)
        total = sum(durations)
        f = self.faults
        injected = (f.estop_after_s, f.supervision_after_s, f.guardstop_after_s, f.singularity_after_s)
        if self.driver is not None and all(x is None for x in injected):
            limit = (
                float(self._symbol(task, "force_limit_n"))
                if (task, self.MODULE, "force_limit_n") in self.controller.state.symbols
                else 0.0
            )
            code, final = await self.driver.move(task, targets, limit, int(float(self._symbol(task, "cmd_kind"))) == 2)
            self.controller.state.joints[mu] = final
            if code == 50204:
                self.controller.add_elog(50204, "Motion supervision", desc=f"{mu}: collision detected")
            return code
        if f.estop_after_s is not None and f.estop_after_s < total:
            await asyncio.sleep(f.estop_after_s * self.time_scale)
            f.estop_after_s = None
            self.controller.emergency_stop()
            return None
        if f.guardstop_after_s is not None and f.guardstop_after_s < total:
            await asyncio.sleep(f.guardstop_after_s * self.time_scale)
            f.guardstop_after_s = None
            self.controller.guard_stop()
            return None
        if f.singularity_after_s is not None and f.singularity_after_s < total:
            await asyncio.sleep(f.singularity_after_s * self.time_scale)
            f.singularity_after_s = None
            self.controller.add_elog(50026, "Close to singularity", desc=f"{mu}: joint path near a singularity")
            return 50026
        if f.supervision_after_s is not None and f.supervision_after_s < total:
            await asyncio.sleep(f.supervision_after_s * self.time_scale)
            f.supervision_after_s = None
            self.controller.add_elog(50204, "Motion supervision", desc=f"{mu}: collision detected")
            return 50204
        await asyncio.sleep(total * self.time_scale)
        self.controller.state.joints[mu] = targets[-1]
        return 0
