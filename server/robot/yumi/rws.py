"""An async client for ABB Robot Web Services 1.0 (RobotWare 6, the IRC5 controller of the YuMi).

One ``httpx.AsyncClient`` per controller: Digest auth whose challenge is reused (one handshake per session), the
session cookies (``-http-session-``, ``ABBCX``) kept, ``GET /logout`` on close. Reads ask for JSON (``json=1``) and
are retried on 503 and timeouts; writes are serialised and never retried, since a repeated write may act twice.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import random
import re
import xml.etree.ElementTree as ET
from collections.abc import AsyncIterator, Mapping, Sequence
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Any

import httpx
import websockets
from websockets.asyncio.client import ClientConnection
from websockets.typing import Subprotocol

from server.robot.faults import CommunicationTimeout, ControllerError, Disconnected
from server.robot.yumi.literals import JointTarget

RWS_REALM = "validusers@robapi.abb"
SUBSCRIPTION_PROTOCOL = Subprotocol("robapi2_subscription")
_XHTML = "{http://www.w3.org/1999/xhtml}"
_POLL_LINK = re.compile(r'href="(wss?://[^"]+/poll/[^"]+)"')


@dataclass(frozen=True)
class RwsConfig:
    """Where the controller is and how patiently to talk to it."""

    base_url: str = "http://192.168.125.1"  # the IRC5 service port; a lab's WAN address goes in the lab config
    user: str = "Default User"  # RWS's default credentials
    password: str = "robotics"
    timeout_s: float = 5.0
    connect_timeout_s: float = 2.0
    get_attempts: int = 3  # RobotWare serialises requests and now and then answers 503 or times out
    retry_backoff_s: float = 0.05  # doubled per attempt, with jitter
    max_connections: int = 2  # controllers cap concurrent sessions


class RwsError(ControllerError):
    """RWS refused a request: the HTTP status, the controller's (negative) status code and its message."""

    def __init__(self, method: str, path: str, status: int, code: int | None, message: str) -> None:
        detail = f" (code {code})" if code is not None else ""
        super().__init__(f"RWS {method} {path}: HTTP {status}{detail}: {message or 'no message'}", code)
        self.status = status


class RwsAuthError(RwsError):
    """The controller rejected the credentials."""


@dataclass(frozen=True)
class ElogMessage:
    """One event-log entry: sequence number, type (1 info, 2 warning, 3 error), code and title."""

    seq: int
    msgtype: int
    code: int
    title: str
    description: str = ""
    timestamp: str = ""


@dataclass(frozen=True)
class RwsEvent:
    """One change pushed on a subscription: the resource and its ``<span class=...>`` values."""

    resource: str
    values: dict[str, str]


def parse_events(document: str) -> list[RwsEvent]:
    """The events of one XHTML event document (``<li class="...-ev">`` items)."""
    try:
        root = ET.fromstring(document)
    except ET.ParseError:
        return []
    out = []
    for li in root.iter(f"{_XHTML}li"):
        if not li.get("class", "").endswith("-ev"):
            continue
        link = next((a.get("href", "") for a in li.iter(f"{_XHTML}a") if a.get("rel") == "self"), "")
        values = {sp.get("class", ""): (sp.text or "") for sp in li.iter(f"{_XHTML}span")}
        out.append(RwsEvent(link, values))
    return out


class RwsSubscription:
    """An open subscription: iterate it for events; it ends when the controller's socket closes."""

    def __init__(self, client: RwsClient, location: str, ws: ClientConnection) -> None:
        self._client = client
        self.location = location
        self._ws = ws
        self._pending: collections.deque[RwsEvent] = collections.deque()  # one message can carry several events

    def __aiter__(self) -> RwsSubscription:
        return self

    async def __anext__(self) -> RwsEvent:
        while not self._pending:
            try:
                message = await self._ws.recv()
            except websockets.ConnectionClosed:
                raise StopAsyncIteration from None
            self._pending.extend(parse_events(message if isinstance(message, str) else message.decode()))
        return self._pending.popleft()

    async def close(self) -> None:
        await self._ws.close()
        with contextlib.suppress(ControllerError, Disconnected):
            r = await self._client._send("DELETE", self.location)
            self._client._check("DELETE", self.location, r)


def _states(body: Mapping[str, Any]) -> list[dict[str, Any]]:
    embedded = body.get("_embedded") or {}
    states = embedded.get("_state") or embedded.get("resources") or []
    return [s for s in states if isinstance(s, dict)]


def _first(body: Mapping[str, Any], path: str) -> dict[str, Any]:
    states = _states(body)
    if not states:
        raise ControllerError(f"RWS {path}: the reply holds no state")
    return states[0]


class RwsClient:
    """An RWS 1.0 session. Use as ``async with RwsClient(cfg) as rws:``; every call raises a typed fault."""

    def __init__(self, cfg: RwsConfig | None = None, *, transport: httpx.AsyncBaseTransport | None = None) -> None:
        self.cfg = cfg or RwsConfig()
        c = self.cfg
        self._http = httpx.AsyncClient(
            base_url=c.base_url,
            auth=httpx.DigestAuth(c.user, c.password),
            timeout=httpx.Timeout(c.timeout_s, connect=c.connect_timeout_s),
            limits=httpx.Limits(max_connections=c.max_connections),
            transport=transport,
        )
        self._write_lock = asyncio.Lock()
        self._closed = False

    async def __aenter__(self) -> RwsClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def close(self) -> None:
        """Log out (freeing the controller's session slot) and close the connections; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            await self._http.get("/logout", timeout=self.cfg.connect_timeout_s)
        except httpx.HTTPError:
            pass  # the controller is gone: its session will time out by itself
        finally:
            await self._http.aclose()

    @property
    def cookies(self) -> httpx.Cookies:
        return self._http.cookies

    # ------------------------------------------------------------------ transport
    async def _send(self, method: str, path: str, **kw: Any) -> httpx.Response:
        try:
            return await self._http.request(method, path, **kw)
        except httpx.TimeoutException as e:
            raise CommunicationTimeout(f"RWS {method} {path}", self.cfg.timeout_s) from e
        except httpx.TransportError as e:
            raise Disconnected(f"RWS {method} {path}: {e}") from e

    @staticmethod
    def _check(method: str, path: str, r: httpx.Response) -> None:
        if r.status_code < 400:
            return
        code: int | None = None
        message = ""
        try:
            body = r.json()
            status = (body.get("_embedded") or {}).get("status") or body.get("status") or {}
            raw = status.get("code") if isinstance(status, dict) else None
            code = int(raw) if raw is not None else None
            message = str(body.get("msg") or (status.get("msg", "") if isinstance(status, dict) else ""))
        except (ValueError, TypeError, AttributeError):
            message = r.text[:200]
        cls = RwsAuthError if r.status_code == 401 else RwsError
        raise cls(method, path, r.status_code, code, message)

    async def get(self, path: str, params: Mapping[str, str] | None = None) -> dict[str, Any]:
        """A JSON read, retried on 503 and timeouts (reads are idempotent)."""
        query = {"json": "1", **(params or {})}
        attempts = max(1, self.cfg.get_attempts)
        for attempt in range(attempts):
            last = attempt == attempts - 1
            try:
                r = await self._send("GET", path, params=query)
            except CommunicationTimeout:
                if last:
                    raise
            else:
                if r.status_code != 503 or last:
                    self._check("GET", path, r)
                    try:
                        return dict(r.json()) if r.content else {}
                    except ValueError as e:
                        raise ControllerError(f"RWS GET {path}: the reply is not JSON") from e
            await asyncio.sleep(self.cfg.retry_backoff_s * 2**attempt * (0.5 + random.random()))
        raise AssertionError("unreachable")

    async def post(self, path: str, action: str | None = None, data: Mapping[str, str] | None = None) -> httpx.Response:
        """A write (form-encoded, as RWS wants it). Serialised, and never retried."""
        params = {"json": "1"} | ({"action": action} if action else {})
        async with self._write_lock:
            r = await self._send("POST", path, params=params, data=dict(data or {}))
        self._check("POST", path, r)
        return r

    async def subscribe(self, resources: Sequence[str | tuple[str, int]], priority: int = 1) -> RwsSubscription:
        """Subscribe to resources, each with its priority or ``priority`` (0 low, 1 medium, 2 high: IO and PERS
        data only), and open the event socket with the session's cookies."""
        form: dict[str, Any] = {"resources": [str(i) for i in range(1, len(resources) + 1)]}
        for i, item in enumerate(resources, 1):
            res, prio = item if isinstance(item, tuple) else (item, priority)
            form[str(i)] = res
            form[f"{i}-p"] = str(prio)
        async with self._write_lock:
            r = await self._send("POST", "/subscription", data=form)
        self._check("POST", "/subscription", r)
        m = _POLL_LINK.search(r.text)
        if m is None:
            raise ControllerError("RWS /subscription: the reply holds no ws://.../poll link")
        cookies = "; ".join(f"{k}={v}" for k, v in self._http.cookies.items())
        try:
            ws = await websockets.connect(
                m.group(1),
                additional_headers={"Cookie": cookies},
                subprotocols=[SUBSCRIPTION_PROTOCOL],
                open_timeout=self.cfg.connect_timeout_s,
            )
        except (OSError, websockets.InvalidHandshake, TimeoutError) as e:
            raise Disconnected(f"RWS subscription socket {m.group(1)}: {e}") from e
        return RwsSubscription(self, r.headers.get("location", "/subscription"), ws)

    # ------------------------------------------------------------------ panel and execution
    async def system(self) -> dict[str, str]:
        """RobotWare version and system name."""
        s = _first(await self.get("/rw/system"), "/rw/system")
        return {"rwversion": str(s.get("rwversion", "")), "name": str(s.get("name", ""))}

    async def ctrlstate(self) -> str:
        """motoron, motoroff, guardstop, emergencystop, emergencystopreset, init or sysfail."""
        return str(_first(await self.get("/rw/panel/ctrlstate"), "ctrlstate")["ctrlstate"])

    async def opmode(self) -> str:
        """``AUTO``, ``MANR``, ``MANF``, ``INIT``, ``AUTO_CH``, ``MANF_CH`` or ``UNDEF``."""
        return str(_first(await self.get("/rw/panel/opmode"), "opmode")["opmode"])

    async def execution(self) -> str:
        """RAPID's execution state: ``running`` or ``stopped``."""
        return str(_first(await self.get("/rw/rapid/execution"), "execution")["ctrlexecstate"])

    async def start_rapid(self, cycle: str = "forever") -> None:
        await self.post(
            "/rw/rapid/execution",
            "start",
            {
                "regain": "continue",
                "execmode": "continue",
                "cycle": cycle,
                "condition": "none",
                "stopatbp": "disabled",
                "alltaskbytsp": "false",
            },
        )

    async def stop_rapid(self, mode: str = "stop") -> None:
        """Stop RAPID: ``cycle``, ``instr``, ``stop`` or ``qstop`` (the quick stop the host's soft stop uses)."""
        await self.post("/rw/rapid/execution", "stop", {"stopmode": mode, "usetsp": "normal"})

    async def reset_pp(self) -> None:
        """Program pointer to main (RAPID must be stopped)."""
        await self.post("/rw/rapid/execution", "resetpp")

    @asynccontextmanager
    async def mastership(self) -> AsyncIterator[None]:
        """Hold the controller's mastership for the block; it is released even when the block fails."""
        await self.post("/rw/mastership", "request")
        try:
            yield
        finally:
            await asyncio.shield(self.post("/rw/mastership", "release"))

    # ------------------------------------------------------------------ RAPID data and modules
    @staticmethod
    def _symbol_path(task: str, module: str, name: str) -> str:
        return f"/rw/rapid/symbol/data/RAPID/{task}/{module}/{name}"

    async def read_symbol(self, task: str, module: str, name: str) -> str:
        """A RAPID variable's literal (``literals.parse_value`` reads it)."""
        path = self._symbol_path(task, module, name)
        return str(_first(await self.get(path), path)["value"])

    async def write_symbol(self, task: str, module: str, name: str, literal: str) -> None:
        await self.post(self._symbol_path(task, module, name), "set", {"value": literal})

    async def upload(self, remote_path: str, content: bytes) -> None:
        """Write a file on the controller (``$HOME/...``) through the file service."""
        async with self._write_lock:
            r = await self._send("PUT", f"/fileservice/{remote_path}", content=content)
        self._check("PUT", remote_path, r)

    async def download(self, remote_path: str) -> bytes:
        r = await self._send("GET", f"/fileservice/{remote_path}")
        self._check("GET", remote_path, r)
        return r.content

    async def load_module(self, task: str, remote_path: str) -> None:
        """Load (or replace) a RAPID module into a task; needs mastership and RAPID stopped."""
        await self.post(f"/rw/rapid/tasks/{task}", "loadmod", {"modulepath": remote_path, "replace": "true"})

    async def unload_module(self, task: str, module: str) -> None:
        await self.post(f"/rw/rapid/tasks/{task}", "unloadmod", {"module": module})

    async def tasks(self) -> list[dict[str, str]]:
        return [{k: str(v) for k, v in s.items()} for s in _states(await self.get("/rw/rapid/tasks"))]

    # ------------------------------------------------------------------ motion system, IO, event log
    async def jointtarget(self, mechunit: str) -> JointTarget:
        """The current joint target of ``ROB_L`` or ``ROB_R`` (degrees, ABB order)."""
        path = f"/rw/motionsystem/mechunits/{mechunit}/jointtarget"
        s = _first(await self.get(path), path)
        try:
            rax = tuple(float(s[f"rax_{i}"]) for i in range(1, 7))
            eax = tuple(float(s[f"eax_{c}"]) for c in "abcdef")
        except (KeyError, ValueError) as e:
            raise ControllerError(f"RWS {path}: malformed joint target {s!r}") from e
        return JointTarget(
            (rax[0], rax[1], rax[2], rax[3], rax[4], rax[5]), (eax[0], eax[1], eax[2], eax[3], eax[4], eax[5])
        )

    async def signal(self, name: str) -> str:
        return str(_first(await self.get(f"/rw/iosystem/signals/{name}"), name)["lvalue"])

    async def set_signal(self, name: str, value: str) -> None:
        await self.post(f"/rw/iosystem/signals/{name}", "set", {"lvalue": value})

    async def elog(self, since_seq: int = 0, domain: int = 0) -> list[ElogMessage]:
        """Event-log entries newer than ``since_seq``, oldest first."""
        body = await self.get(f"/rw/elog/{domain}", {"lang": "en"})
        out = []
        for s in _states(body):
            try:
                seq = int(str(s.get("_title", "")).rsplit("/", 1)[-1])
                msg = ElogMessage(
                    seq,
                    int(s.get("msgtype", 0)),
                    int(s.get("code", 0)),
                    str(s.get("title", "")),
                    str(s.get("desc", "")),
                    str(s.get("tstamp", "")),
                )
            except ValueError:
                continue
            if msg.seq > since_seq:
                out.append(msg)
        return sorted(out, key=lambda m: m.seq)
