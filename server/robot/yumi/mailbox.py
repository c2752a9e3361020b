"""The host side of the RAPID command server (``rapid/sgtm_server.mod``): install it, send it commands, await them.

A command is its payload (trajectory arrays or a gripper command) written into the task's mailbox, then ``cmd_seq``
bumped; RAPID runs it and copies ``cmd_seq`` into ``ack_seq``. Before sending, the host reads both numbers: a
command still pending is awaited, never sent again, so a retried call cannot move the arm twice.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from server.core import Arm, Grip
from server.robot.faults import (
    CommunicationTimeout,
    ControllerError,
    Disconnected,
    MotionSupervision,
    RobotFault,
    SafetyStop,
)
from server.robot.yumi.literals import JointTarget, RapidLiteralError, format_num, format_value, parse_value, speeddata
from server.robot.yumi.rws import RwsClient

MODULE_FILE = "sgtm_server.mod"
KIND_MOVE, KIND_SYNC_MOVE, KIND_GRIPPER = 1, 2, 3
GRIP_CODES = {Grip.OPEN: 0, Grip.CAGE: 1, Grip.PINCH: 2}
ERR_BAD_COMMAND, ERR_HEARTBEAT = -1, -2
ELOG_MOTION_SUPERVISION = 50204
ELOG_NEAR_SINGULARITY = 50026
ZONE_FINE = "[TRUE,0,0,0,0,0,0]"
ZONE_Z10 = "[FALSE,10,15,15,1.5,15,1.5]"  # RAPID's z10: corners of a multi-point path are blended by 10 mm


def module_text() -> str:
    """The RAPID module shipped in the package."""
    return (resources.files("server.robot.yumi") / "rapid" / MODULE_FILE).read_text()


def module_version(text: str) -> int:
    m = re.search(r"PERS\s+num\s+server_version\s*:=\s*(\d+)\s*;", text)
    if m is None:
        raise ValueError("the RAPID module declares no server_version")
    return int(m.group(1))


@dataclass(frozen=True)
class MailboxConfig:
    """The module's names on the controller, its array size and how long to wait for acknowledgements."""

    module: str = "SGTM_Server"
    remote_path: str = "$HOME/sgtm_server.mod"
    tasks: Mapping[Arm, str] = field(default_factory=lambda: {Arm.LEFT: "T_ROB_L", Arm.RIGHT: "T_ROB_R"})
    max_points: int = 64  # the traj/spd/zn array size in the module
    ack_factor: float = 1.5  # deadline = planned duration x this + ack_margin_s
    ack_margin_s: float = 2.0
    poll_s: float = 0.05  # polling of ack_seq while the subscription socket is down
    subscribe: bool = True  # acknowledgements pushed over a PERS subscription when the robot driver watches
    watched_poll_s: float = 1.0  # a safety-net poll while the subscription is up
    resubscribe_s: float = 1.0
    state_check_s: float = 0.25  # while awaiting an acknowledgement, look at the panel and RAPID this often
    max_grip_force_n: float = 20.0  # the SmartGripper's hold-force range
    max_grip_width_mm: float = 25.0


def fault_for(task: str, code: int) -> ControllerError | Disconnected:
    """The typed fault for a non-zero ``err_code`` (a RAPID ERRNO, an event-log code or the module's own)."""
    if code == ELOG_MOTION_SUPERVISION:
        return MotionSupervision(f"{task}: motion supervision stopped the arm (elog {code})", code)
    if code == ELOG_NEAR_SINGULARITY:
        return ControllerError(f"{task}: the controller stopped close to a singularity (elog {code})", code)
    if code == ERR_HEARTBEAT:
        return Disconnected(f"{task}: RAPID stopped the arm: the host's heartbeat went silent")
    if code == ERR_BAD_COMMAND:
        return ControllerError(f"{task}: the command server did not know the command", code)
    return ControllerError(f"{task}: RAPID error {code}", code)


@dataclass(frozen=True)
class TaskCommand:
    """One task's payload: symbol name → literal, written before ``cmd_kind`` and the bump of ``cmd_seq``."""

    kind: int
    payload: dict[str, str]


class AckWatcher:
    """``ack_seq`` of every task over a high-priority PERS subscription, re-subscribing after a dropped socket.
    While it is down (``live`` False) the mailbox polls."""

    def __init__(self, mailbox: RapidMailbox) -> None:
        self.mailbox = mailbox
        self.acks: dict[str, int] = {}
        self.ctrlstate: str | None = None  # pushed with the acknowledgements, so a stop is seen without polling
        self.execution: str | None = None
        self.live = False
        self.subscriptions = 0
        self._changed = asyncio.Event()
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        self._task = asyncio.create_task(self._run())

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
            self._task = None
        self.live = False

    async def wait(self, timeout_s: float) -> None:
        """Until the next pushed acknowledgement, or ``timeout_s``."""
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._changed.wait(), timeout_s)

    async def _run(self) -> None:
        m = self.mailbox
        names = {f"/rw/rapid/symbol/data/RAPID/{t}/{m.cfg.module}/ack_seq;value": t for t in m.cfg.tasks.values()}
        # high priority is for PERS data and IO only; the panel and RAPID's state go at medium
        resources = [(r, 2) for r in names] + [("/rw/panel/ctrlstate", 1), ("/rw/rapid/execution;ctrlexecstate", 1)]
        while True:
            sub = None
            try:
                sub = await m.rws.subscribe(resources)
                self.subscriptions += 1
                self.ctrlstate, self.execution = await m.rws.ctrlstate(), await m.rws.execution()
                self.live = True
                async for ev in sub:
                    task = names.get(ev.resource)
                    value = ev.values.get("value", "")
                    if task is not None and value:
                        self.acks[task] = int(float(value))
                    elif "ctrlstate" in ev.values:
                        self.ctrlstate = ev.values["ctrlstate"]
                    elif "ctrlexecstate" in ev.values:
                        self.execution = ev.values["ctrlexecstate"]
                    else:
                        continue
                    done, self._changed = self._changed, asyncio.Event()
                    done.set()
            except (RobotFault, ValueError, OSError):
                pass  # the mailbox polls meanwhile; try again
            finally:
                self.live = False
                self.ctrlstate = self.execution = None  # never trusted once the socket is gone
                if sub is not None:
                    with contextlib.suppress(Exception):
                        await asyncio.shield(sub.close())
            await asyncio.sleep(m.cfg.resubscribe_s)


class RapidMailbox:
    """Commands to the RAPID command server of both motion tasks over one RWS session."""

    def __init__(self, rws: RwsClient, cfg: MailboxConfig | None = None) -> None:
        self.rws = rws
        self.cfg = cfg or MailboxConfig()
        self.version = module_version(module_text())
        self._heartbeat = 0
        self.watcher: AckWatcher | None = None

    async def watch(self) -> None:
        """Have acknowledgements pushed over a subscription (polling stays as the fallback)."""
        if self.cfg.subscribe and self.watcher is None:
            self.watcher = AckWatcher(self)
            self.watcher.start()

    async def unwatch(self) -> None:
        if self.watcher is not None:
            await self.watcher.stop()
            self.watcher = None

    async def _read_num(self, task: str, name: str) -> float:
        text = await self.rws.read_symbol(task, self.cfg.module, name)
        value = parse_value(text)
        if not isinstance(value, float):
            raise ControllerError(f"{task}/{name}: expected a num, got {text!r}")
        return value

    async def _write(self, task: str, name: str, literal: str) -> None:
        await self.rws.write_symbol(task, self.cfg.module, name, literal)

    # ------------------------------------------------------------------ installation
    async def installed_version(self, task: str) -> int | None:
        try:
            return int(await self._read_num(task, "server_version"))
        except (ControllerError, RapidLiteralError):
            return None

    async def install(self) -> bool:
        """Upload and load the module where a task lacks it or runs another version; returns whether it loaded.

        Loading needs RAPID stopped and mastership; RAPID is started again from main afterwards.
        """
        tasks = list(self.cfg.tasks.values())
        versions = [await self.installed_version(t) for t in tasks]
        if all(v == self.version for v in versions):
            return False
        await self.rws.stop_rapid()
        await self.rws.upload(self.cfg.remote_path, module_text().encode())
        async with self.rws.mastership():
            for t in tasks:
                await self.rws.load_module(t, self.cfg.remote_path)
            await self.rws.reset_pp()
        await self.rws.start_rapid()
        for t in tasks:
            got = await self.installed_version(t)
            if got != self.version:
                raise ControllerError(f"{t}: the command server reports version {got}, expected {self.version}")
        return True

    # ------------------------------------------------------------------ commands
    async def check_running(self, state: str | None = None, execution: str | None = None) -> None:
        """Raise ``SafetyStop`` in emergency or guard stop or with the motors off, ``ControllerError`` when RAPID
        stopped: a command cannot be acknowledged then. States not given (pushed) are read."""
        state = state or await self.rws.ctrlstate()
        if state in ("emergencystop", "emergencystopreset", "guardstop", "motoroff"):
            raise SafetyStop(f"the controller is in {state}: motion stopped (motors are never restarted for you)")
        if (execution or await self.rws.execution()) != "running":
            raise ControllerError("RAPID execution stopped while a command was running")

    async def _await_ack(self, task: str, seq: int, budget_s: float) -> None:
        """Pushed acknowledgements while the subscription is up (with a slow safety-net poll), polling otherwise."""
        start = time.monotonic()
        checked = polled = start
        w = self.watcher
        while True:
            now = time.monotonic()
            live = w is not None and w.live
            if w is not None and w.acks.get(task) == seq:
                return
            if not live or now - polled >= self.cfg.watched_poll_s:
                if int(await self._read_num(task, "ack_seq")) == seq:
                    return
                polled = now
            if now - start > budget_s:
                raise CommunicationTimeout(f"{task}: acknowledgement of command {seq}", round(budget_s, 2))
            pushed = live and w is not None and w.ctrlstate is not None and w.execution is not None
            if pushed and w is not None:
                await self.check_running(w.ctrlstate, w.execution)  # pushed: no request
            if now - checked > (self.cfg.watched_poll_s if pushed else self.cfg.state_check_s):
                await self.check_running()  # while pushed, a slow safety net against a lost event
                checked = now
            if live and w is not None:
                await w.wait(self.cfg.state_check_s)
            else:
                await asyncio.sleep(self.cfg.poll_s)

    async def send(self, commands: Mapping[str, TaskCommand], planned_s: float) -> None:
        """Send one command to each named task and await every acknowledgement; raise the first task's fault.

        A task with a command still pending is first awaited (its sequence numbers say so), never re-sent.
        """
        budget = planned_s * self.cfg.ack_factor + self.cfg.ack_margin_s
        seqs: dict[str, int] = {}
        for task in commands:
            cmd, ack = int(await self._read_num(task, "cmd_seq")), int(await self._read_num(task, "ack_seq"))
            if cmd != ack:
                await self._await_ack(task, cmd, budget)
            seqs[task] = cmd + 1
        for task, c in commands.items():
            for name, literal in c.payload.items():
                await self._write(task, name, literal)
            await self._write(task, "cmd_kind", format_num(c.kind))
        for task, seq in seqs.items():  # the bumps last and together, so synchronised tasks start together
            await self._write(task, "cmd_seq", format_num(seq))
        await asyncio.gather(*(self._await_ack(t, s, budget) for t, s in seqs.items()))
        for task in commands:
            code = int(await self._read_num(task, "err_code"))
            if code != 0:
                raise fault_for(task, code)

    def _trajectory(self, q: np.ndarray, tcp_mps: float, wrist_rps: float) -> dict[str, str]:
        """The payload of one trajectory chunk: points padded to the array size, blended corners, a fine stop."""
        n, size = len(q), self.cfg.max_points
        if not 1 <= n <= size:
            raise RapidLiteralError(f"a command holds 1 to {size} points, got {n}")
        targets = [JointTarget.from_urdf(p) for p in q]
        targets += [targets[-1]] * (size - n)
        spd = speeddata(tcp_mps, wrist_rps)
        zones = [ZONE_Z10] * (n - 1) + [ZONE_FINE] * (size - n + 1)
        return {
            "n_pts": format_num(n),
            "traj": "[" + ",".join(t.literal() for t in targets) + "]",
            "spd": "[" + ",".join([spd] * size) + "]",
            "zn": "[" + ",".join(zones) + "]",
        }

    async def move(
        self,
        paths: Mapping[Arm, np.ndarray],
        tcp_mps: float,
        wrist_rps: float,
        planned_s: float,
        force_limit_n: float | None = None,
    ) -> None:
        """Joint-space paths (N x 7, URDF order, radians) that the gate validated; two arms move synchronised.
        With ``force_limit_n`` RAPID tightens motion supervision for the move.

        Paths longer than the module's arrays go in consecutive chunks that share their joining point.
        """
        arrays = {a: np.asarray(p, dtype=np.float64) for a, p in paths.items()}
        for a, q in arrays.items():
            if q.ndim != 2 or q.shape[1] != 7 or not np.isfinite(q).all():
                raise RapidLiteralError(f"{a.value} arm: a path is N x 7 finite joint angles, got {q.shape}")
        sync = len(arrays) > 1
        if sync and len({len(q) for q in arrays.values()}) != 1:
            raise RapidLiteralError("synchronised paths need the same number of points")
        n = len(next(iter(arrays.values())))
        step = self.cfg.max_points - 1
        starts = list(range(0, max(n - 1, 1), step))
        for k, i in enumerate(starts):
            j = min(i + self.cfg.max_points, n)
            share = planned_s * (j - i) / max(n, 1)
            limit = {"force_limit_n": format_num(round(force_limit_n or 0.0, 2))}
            cmds = {
                self.cfg.tasks[a]: TaskCommand(
                    KIND_SYNC_MOVE if sync else KIND_MOVE, self._trajectory(q[i:j], tcp_mps, wrist_rps) | limit
                )
                for a, q in arrays.items()
            }
            await self.send(cmds, share if k < len(starts) - 1 else planned_s - share * k)

    async def gripper(self, arm: Arm, grip: Grip, width_mm: float, force_n: float) -> None:
        """OPEN → ``g_GripOut``, CAGE → ``g_MoveTo width``, PINCH → ``g_GripIn \\holdForce``, within the
        SmartGripper's ranges."""
        c = self.cfg
        if not 0.0 <= width_mm <= c.max_grip_width_mm:
            raise ValueError(f"gripper width {width_mm} mm is outside 0–{c.max_grip_width_mm} mm")
        if not 0.0 <= force_n <= c.max_grip_force_n:
            raise ValueError(f"grip force {force_n} N is outside 0–{c.max_grip_force_n} N")
        payload = {
            "grip_cmd": format_num(GRIP_CODES[grip]),
            "grip_mm": format_num(round(width_mm, 2)),
            "grip_force": format_num(round(force_n, 2)),
        }
        await self.send({c.tasks[arm]: TaskCommand(KIND_GRIPPER, payload)}, planned_s=1.0)

    async def needs_recovery(self) -> bool:
        """Whether a task holds an unacknowledged command (its host is gone) or was stopped by a silent host."""
        for task in self.cfg.tasks.values():
            cmd, ack = await self._read_num(task, "cmd_seq"), await self._read_num(task, "ack_seq")
            if cmd != ack or int(await self._read_num(task, "err_code")) == ERR_HEARTBEAT:
                return True
        return False

    async def discard_pending(self) -> None:
        """Mark every task's last command done (``ack_seq := cmd_seq``) while RAPID is stopped, so that restarting
        RAPID never runs the command a stop interrupted again."""
        for task in self.cfg.tasks.values():
            cmd = await self._read_num(task, "cmd_seq")
            await self._write(task, "ack_seq", format_num(cmd))
            await self._write(task, "err_code", "0")

    async def beat(self) -> None:
        """One host heartbeat in every task: RAPID stops the arm when these stop arriving."""
        self._heartbeat = (self._heartbeat + 1) % 1_000_000
        for task in self.cfg.tasks.values():
            await self._write(task, "host_heartbeat", format_value(float(self._heartbeat)))
