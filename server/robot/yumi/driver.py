"""The ABB YuMi as a ``BimanualRobot``: RWS for state and supervision, the RAPID command server for motion.

Every Cartesian target is checked before anything is sent: against the arm's configured workspace box, the
speed caps and the motion gate (inverse kinematics, joint limits, singularities, joint jumps), and the validated
joint path runs as ``MoveAbsJ`` (``SyncMoveOn`` for two arms). Faults arrive typed: an emergency or guard stop is
a ``SafetyStop`` and motors are never switched on by the service; motion supervision ends a force-limited move
the way the paper's torque limit did. A cancelled motion sends RAPID a quick stop, shielded from the cancellation.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator, Awaitable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import httpx
import numpy as np

from server.core import Arm, Grip, MotionResult, Pose, RobotState
from server.robot.faults import CommunicationTimeout, MotionSupervision, RobotFault, SafetyStop, Unreachable
from server.robot.trajectory import MotionLimits, plan
from server.robot.yumi.gate import ReachGate
from server.robot.yumi.kinematics import KinematicsConfig, YumiKinematics
from server.robot.yumi.mailbox import MailboxConfig, RapidMailbox
from server.robot.yumi.rws import RwsClient, RwsConfig

T = TypeVar("T")
MECHUNITS = {Arm.LEFT: "ROB_L", Arm.RIGHT: "ROB_R"}


@dataclass(frozen=True)
class WorkspaceBox:
    """Where one arm's tool centre point may go (m, robot base frame)."""

    x_m: tuple[float, float] = (0.12, 0.62)  # the original code's picking box, trimmed to the arms' reach
    y_m: tuple[float, float] = (-0.50, 0.50)
    z_m: tuple[float, float] = (0.0, 0.75)  # from the table top (z = 0) to the shake's 0.7 m lift

    def check(self, arm: Arm, p: Sequence[float] | np.ndarray) -> None:
        for k, (lo, hi) in enumerate((self.x_m, self.y_m, self.z_m)):
            if not lo <= p[k] <= hi:
                target = tuple(float(v) for v in p)
                raise Unreachable(
                    arm.value, target, f"{'xyz'[k]} = {p[k]:.3f} m is outside the safety box [{lo}, {hi}]"
                )


@dataclass(frozen=True)
class YumiSafety:
    """Limits the driver enforces before it sends anything."""

    boxes: Mapping[Arm, WorkspaceBox] = field(default_factory=lambda: {a: WorkspaceBox() for a in Arm})
    max_speed_mps: float = 1.0  # every motion is slowed to this cap (the YuMi's rated TCP speed is 1.5 m/s)
    max_wrist_rps: float = 6.98  # YuMi joints 4-6 (URDF velocity limit)
    max_grip_force_n: float = 20.0


@dataclass(frozen=True)
class YumiConfig:
    """Everything the driver needs to talk to one YuMi."""

    rws: RwsConfig = field(default_factory=RwsConfig)
    mailbox: MailboxConfig = field(default_factory=MailboxConfig)
    safety: YumiSafety = field(default_factory=YumiSafety)
    kinematics: KinematicsConfig = field(default_factory=KinematicsConfig)
    limits: MotionLimits = field(default_factory=MotionLimits)
    cage_width_mm: float = 2.0  # jaws partly open so the fingers' feet close the cage (the original used 2 mm)
    pinch_force_n: float = 20.0
    heartbeat_s: float = 0.5
    call_timeout_s: float = 60.0  # a backstop around every awaited controller call
    rotate_samples_per_cycle: int = 8


class YumiRobot:
    """The real robot behind the ``BimanualRobot`` protocol. ``async with YumiRobot(cfg) as robot:``."""

    realtime = True

    def __init__(self, cfg: YumiConfig | None = None, *, transport: httpx.AsyncBaseTransport | None = None) -> None:
        self.cfg = cfg or YumiConfig()
        self.rws = RwsClient(self.cfg.rws, transport=transport)
        self.mailbox = RapidMailbox(self.rws, self.cfg.mailbox)
        self.kinematics = YumiKinematics(self.cfg.kinematics)
        self.gate = ReachGate(self.kinematics)
        self._grips: dict[Arm, Grip] = {a: Grip.OPEN for a in Arm}
        self._heartbeat: asyncio.Task[None] | None = None
        self._t0 = time.monotonic()

    async def __aenter__(self) -> YumiRobot:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ------------------------------------------------------------------ session
    async def preflight(self) -> None:
        """Refuse to start unless the controller is in AUTO with motors on; install the command server; recover
        RAPID if it is stopped, was stopped by a silent host, or holds a command no one is waiting for."""
        opmode = await self._call(self.rws.opmode())
        if opmode != "AUTO":
            raise SafetyStop(f"the controller is in {opmode}: turn the key to AUTO on the controller")
        state = await self._call(self.rws.ctrlstate())
        if state != "motoron":
            raise SafetyStop(
                f"the controller is in {state}: reset any stop and switch the motors on at the FlexPendant "
                "(the service never does it for you)"
            )
        await self._call(self.mailbox.install())
        running = await self._call(self.rws.execution()) == "running"
        if not running or await self._call(self.mailbox.needs_recovery()):
            await self._restart_rapid()

    async def _restart_rapid(self) -> None:
        """RAPID stopped, every interrupted or orphaned command discarded, program pointer to main, restarted."""
        await self._call(self.rws.stop_rapid("qstop"))
        async with self.rws.mastership():
            await self._call(self.mailbox.discard_pending())  # an interrupted motion must never resume
            await self._call(self.rws.reset_pp())
        await self._call(self.rws.start_rapid())

    async def connect(self) -> None:
        await self.preflight()
        await self.mailbox.watch()
        self._t0 = time.monotonic()
        self._heartbeat = asyncio.create_task(self._beat())

    async def close(self) -> None:
        """Stop the heartbeat (RAPID then holds the arms) and the subscription, and log out."""
        try:
            if self._heartbeat is not None:
                self._heartbeat.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._heartbeat
                self._heartbeat = None
            await self.mailbox.unwatch()
        finally:
            await self.rws.close()

    async def _beat(self) -> None:
        """The host heartbeat; a missed beat is not a fault here (RAPID acts on a silence, the next call sees it)."""
        while True:
            with contextlib.suppress(RobotFault):
                await self.mailbox.beat()
            await asyncio.sleep(self.cfg.heartbeat_s)

    async def _call(self, aw: Awaitable[T], timeout_s: float | None = None) -> T:
        limit = timeout_s or self.cfg.call_timeout_s
        try:
            async with asyncio.timeout(limit):
                return await aw
        except TimeoutError as e:
            raise CommunicationTimeout("YuMi controller call", limit) from e

    @contextlib.asynccontextmanager
    async def _motion(self) -> AsyncIterator[None]:
        """A motion in flight: cancellation or any failure sends RAPID a quick stop, shielded, then re-raises."""
        try:
            yield
        except BaseException:
            with contextlib.suppress(Exception):
                await asyncio.shield(self.rws.stop_rapid("qstop"))
            raise

    # ------------------------------------------------------------------ state
    async def joints(self, arm: Arm) -> np.ndarray:
        """The arm's joint angles in URDF order (radians)."""
        jt = await self._call(self.rws.jointtarget(MECHUNITS[arm]))
        return jt.to_urdf()

    def _pose_of(self, arm: Arm, q: np.ndarray) -> Pose:
        p, r = self.kinematics[arm.value].fk(q)
        return Pose.top_down(p, math.atan2(float(r[1, 0]), float(r[0, 0])))

    async def state(self) -> RobotState:
        poses = {a: self._pose_of(a, await self.joints(a)) for a in Arm}
        return RobotState(
            poses=poses,
            grips=dict(self._grips),
            holding={a: self._grips[a] is not Grip.OPEN for a in Arm},
            time_s=time.monotonic() - self._t0,
            stationary=True,
        )

    def can_reach(self, arm: Arm, pose: Pose, path_from: Pose | None = None) -> bool:
        probe = ReachGate(self.kinematics, self.gate.path_waypoints)
        try:
            self.cfg.safety.boxes[arm].check(arm, pose.position)
            start = None if path_from is None else path_from.as_xyzyaw()
            probe.check(arm, pose.as_xyzyaw(), start=start)
        except Unreachable:
            return False
        return True

    # ------------------------------------------------------------------ motion
    def _limits(self, speed: float | None) -> MotionLimits:
        lim, s = self.cfg.limits, self.cfg.safety
        if speed is not None and speed <= 0:
            raise ValueError(f"speed must be positive, got {speed}")
        v = lim.speed_mps if speed is None else speed
        return MotionLimits(min(v, s.max_speed_mps), lim.accel_mps2, min(lim.wrist_speed_rps, s.max_wrist_rps))

    async def _joint_paths(
        self, targets: Mapping[Arm, Pose | Sequence[Pose]]
    ) -> tuple[dict[Arm, np.ndarray], dict[Arm, np.ndarray]]:
        """Check every waypoint (box, then gate along the path) and return Cartesian and joint paths per arm."""
        cart: dict[Arm, np.ndarray] = {}
        joint: dict[Arm, np.ndarray] = {}
        for arm, t in targets.items():
            seq = [t] if isinstance(t, Pose) else list(t)
            if not seq:
                raise ValueError(f"{arm.value} arm: empty waypoint list")
            q0 = await self.joints(arm)
            start = self._pose_of(arm, q0).as_xyzyaw()
            ways = [start] + [p.as_xyzyaw() for p in seq]
            for k in range(1, len(ways)):  # the short way round for the wrist, as the simulator does
                ways[k][3] = ways[k - 1][3] + (ways[k][3] - ways[k - 1][3] + math.pi) % (2 * math.pi) - math.pi
            for w in ways[1:]:
                self.cfg.safety.boxes[arm].check(arm, w[:3])
            self.gate.start_from(arm, q0)
            qs = [q0] + [self.gate.check(arm, ways[k], start=ways[k - 1]) for k in range(1, len(ways))]
            cart[arm], joint[arm] = np.array(ways), np.array(qs)
        if len(joint) > 1:  # synchronised moves need matching point counts: repeat the shorter paths' ends
            n = max(len(q) for q in joint.values())
            for arm, q in joint.items():
                joint[arm] = np.vstack([q, np.repeat(q[-1:], n - len(q), axis=0)])
        return cart, joint

    async def _run(
        self, joint: dict[Arm, np.ndarray], planned_s: float, limits: MotionLimits, force_limit: float | None
    ) -> MotionResult:
        t0 = time.monotonic()
        stopped = False
        async with self._motion():
            try:
                await self._call(
                    self.mailbox.move(joint, limits.speed_mps, limits.wrist_speed_rps, planned_s, force_limit),
                    planned_s * 2 + self.cfg.call_timeout_s,
                )
            except MotionSupervision:
                if force_limit is None:
                    raise
                stopped = True  # the paper's torque-limit stop: the arm halted against the cable's load
        poses = {a: self._pose_of(a, await self.joints(a)) for a in joint}
        return MotionResult(not stopped, stopped, time.monotonic() - t0, poses, {a: 0.0 for a in Arm})

    async def move(
        self, targets: Mapping[Arm, Pose | Sequence[Pose]], speed: float | None = None, force_limit: float | None = None
    ) -> MotionResult:
        limits = self._limits(speed)
        cart, joint = await self._joint_paths(targets)
        _, planned = plan(cart, limits, 0.05)
        result = await self._run(joint, planned, limits, force_limit)
        if speed is not None and speed > limits.speed_mps:
            result.detail["speed_capped_mps"] = limits.speed_mps
        return result

    async def home(self) -> MotionResult:
        """Both arms to their nice states in joint space."""
        joint = {a: np.array([await self.joints(a), self.kinematics[a.value].nice]) for a in Arm}
        delta = max(float(np.abs(q[1] - q[0]).max()) for q in joint.values())
        limits = self._limits(None)
        for a in Arm:
            self.gate.forget(a)
        return await self._run(joint, delta / (0.5 * limits.wrist_speed_rps), limits, None)

    async def rotate_wrist(
        self, arm: Arm, amplitude_rad: float, cycles: int, frequency_hz: float, radius_m: float = 0.0
    ) -> MotionResult:
        """The shake's wrist oscillation as sampled waypoints; the frequency drops to fit the wrist's limit."""
        if amplitude_rad <= 0 or cycles <= 0 or frequency_hz <= 0:
            raise ValueError("amplitude, cycles and frequency must be positive")
        limits = self._limits(None)
        f = min(frequency_hz, limits.wrist_speed_rps / (2 * math.pi * amplitude_rad))
        start = self._pose_of(arm, await self.joints(arm)).as_xyzyaw()
        pivot = start[:2] - radius_m * np.array([math.cos(start[3]), math.sin(start[3])])
        n = cycles * self.cfg.rotate_samples_per_cycle
        theta = amplitude_rad * np.sin(2 * math.pi * np.arange(1, n + 1) / self.cfg.rotate_samples_per_cycle)
        ang = start[3] + theta
        poses = [
            Pose.top_down((pivot[0] + radius_m * math.cos(a), pivot[1] + radius_m * math.sin(a), start[2]), a)
            for a in ang
        ]
        _, joint = await self._joint_paths({arm: poses})
        result = await self._run(joint, cycles / f, limits, None)
        result.detail.update({"frequency_hz": round(f, 4), "clamped": f < frequency_hz})
        return result

    async def set_grip(self, arm: Arm, grip: Grip) -> None:
        force = min(self.cfg.pinch_force_n, self.cfg.safety.max_grip_force_n) if grip is Grip.PINCH else 0.0
        width = self.cfg.cage_width_mm if grip is Grip.CAGE else 0.0
        async with self._motion():
            await self._call(self.mailbox.gripper(arm, grip, width, force))
        self._grips[arm] = grip

    async def wait(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))

    def add_idle_time(self, seconds: float) -> None:
        """Real time passes on its own: nothing to book."""
        if seconds < 0:
            raise ValueError("idle time cannot be negative")

    async def stop(self) -> None:
        """Quick-stop RAPID (idempotent); the controller holds the arms."""
        await asyncio.shield(self._call(self.rws.stop_rapid("qstop")))

    async def reset(self) -> None:
        """Recover after a fault: RAPID stopped, the interrupted command discarded, program pointer to main,
        restarted; jaws open; home. An emergency or guard stop, or motors off, is the operator's to clear: it raises
        ``SafetyStop``."""
        await self.stop()
        state = await self._call(self.rws.ctrlstate())
        if state != "motoron":
            raise SafetyStop(f"the controller is in {state}: clear it at the robot; the service never restarts motors")
        await self._restart_rapid()
        for arm in Arm:
            await self.set_grip(arm, Grip.OPEN)
        await self.home()
