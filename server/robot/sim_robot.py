"""The simulated YuMi: the ``BimanualRobot`` protocol over the MuJoCo world, and the PhoXi ``DepthCamera`` over the
renderer. Physics and rendering run on one worker thread that owns the world, never on the event loop.

Motions follow time-parametrised paths at YuMi-like limits, every waypoint passes the reachability and
singularity gate, and the robot's clock is simulated time. While nothing touches the cable and it is at rest
(grippers open, the cable slower than ``quiescent_speed_mps`` and in equilibrium), free moves and waits skip the
physics and only advance the clock: the world would not change. A wait also ends its physics early once the
grippers and the cable have come to rest while held (a settle after a tracing pull).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

import numpy as np

from server.core import Arm, Grip, MotionResult, Observation, Pose, RobotState
from server.robot.faults import CameraFault, RobotFault
from server.robot.trajectory import MotionLimits, plan
from server.robot.yumi.gate import ReachGate
from server.sim import topology
from server.sim.labels import scene_labels
from server.sim.render import Capture, Renderer
from server.sim.world import GraspError, World

T = TypeVar("T")


@dataclass(frozen=True)
class SimRobotConfig:
    limits: MotionLimits = field(default_factory=MotionLimits)
    grip_time_s: float = 0.3  # SmartGripper open/close
    sample_dt_s: float = 0.01
    settle_s: float = 0.15  # the controller's fine-point settling at the end of a motion
    quiescent_speed_mps: float = 0.005
    # A resting cable's vertices accelerate < 0.03 m/s² (measured); one just let go of, > 50 m/s² (g / 10 between)
    quiescent_accel_mps2: float = 1.0
    stationary_speed_mps: float = 0.01  # gripper speed below which the camera may expose
    skip_quiescent: bool = True
    # A wait checks this often whether the world has come to rest (grippers and cable still, the cable in
    # equilibrium, held or not); at rest at two checks in a row (a swinging cable is not, at its turning point
    # and a check later), the rest of the wait passes without physics.
    rest_check_s: float = 0.1
    reach_cache_m: float = 0.002  # can_reach answers are shared between poses this close
    reach_cache_rad: float = 0.02  # (and this close in wrist angle)


@dataclass(frozen=True)
class SimCameraConfig:
    capture_s: float = 0.6  # PhoXi M exposure plus transfer at 1032 x 772 (modelled)


@dataclass
class WallProfile:
    """Wall-clock seconds the simulation spent, by what on: stepping physics, checking motions against the
    arms' kinematics before they run, rendering camera frames. (Perception and planning are booked by the trial.)"""

    physics_s: float = 0.0
    motion_checks_s: float = 0.0
    render_s: float = 0.0
    skipped_sim_s: float = 0.0  # simulated time that passed without physics (nothing touching a resting cable)

    @contextlib.contextmanager
    def timed(self, key: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            setattr(self, key, getattr(self, key) + time.perf_counter() - t0)

    def to_dict(self) -> dict[str, float]:
        return {k: round(v, 2) for k, v in asdict(self).items()}


class SimRobot:
    """``BimanualRobot`` on a simulated world. Owns the world; all access goes through its worker thread."""

    realtime = False

    def __init__(self, world: World, cfg: SimRobotConfig | None = None, gate: ReachGate | None = None) -> None:
        self.world = world
        self.cfg = cfg or SimRobotConfig()
        self.gate = gate or ReachGate(strict_paths=False)
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sim-physics")
        self._skipped_s = 0.0
        self._commanded: dict[Arm, Grip] = dict(world.grips)
        self.wall = WallProfile()
        # Kinematic answers by rounded pose: planners ask about the same poses many times, and an unreachable
        # pose costs every IK restart (~0.4 s) to refuse.
        self._reach_cache: dict[tuple[Any, ...], bool] = {}

    # ----------------------------------------------------------------- plumbing
    async def run(self, fn: Callable[[], T]) -> T:
        """Run ``fn`` on the physics thread (the only thread that touches the world)."""
        return await asyncio.get_running_loop().run_in_executor(self._executor, fn)

    def close(self) -> None:
        self._executor.shutdown(wait=True)

    def wall_profile(self) -> dict[str, float]:
        """Where the simulation's wall-clock time went so far (physics, motion checks, rendering)."""
        return self.wall.to_dict()

    @property
    def time_s(self) -> float:
        return self.world.time + self._skipped_s

    def _quiescent(self) -> bool:
        w = self.world
        return (
            self.cfg.skip_quiescent
            and all(g is Grip.OPEN for g in w.grips.values())
            and w.cable_at_rest(self.cfg.quiescent_speed_mps, self.cfg.quiescent_accel_mps2)
        )

    def _pose(self, arm: Arm) -> Pose:
        return Pose.from_xyzyaw(self.world.gripper_pose(arm))

    def _poses(self) -> dict[Arm, Pose]:
        return {a: self._pose(a) for a in Arm}

    def _holding(self, arm: Arm) -> bool:
        w = self.world
        if w.pinched_vertex(arm) is not None:
            return True
        if w.grips[arm] is Grip.OPEN:
            return False
        tcp = w.data.site_xpos[w.grippers[arm].site_id]
        return w.nearest_vertex(tcp)[1] <= w.cfg.gripper.ring_half_size_m + w.cfg.cable.spacing_m / 2

    def _stationary(self) -> bool:
        w = self.world
        return all(
            float(np.abs(w.data.qvel[h.dof_adr[:3]]).max()) < self.cfg.stationary_speed_mps for h in w.grippers.values()
        )

    # ------------------------------------------------------------------ motion
    def _execute(
        self,
        paths: dict[Arm, np.ndarray],
        force_limit: float | None,
        limits: MotionLimits,
        detail: dict[str, Any] | None = None,
        joint_space: bool = False,
    ) -> MotionResult:
        """Gate every waypoint of every arm, then run the motion (or skip it while nothing touches the cable).

        ``joint_space`` moves (home, recovery) check only their targets: the controller interpolates joints.
        """
        with self.wall.timed("motion_checks_s"):
            for arm, w in paths.items():
                if joint_space:
                    self.gate.forget(arm)
                    self.gate.check(arm, w[-1])
                    continue
                for k in range(1, len(w)):
                    self.gate.check(arm, w[k], start=w[k - 1])
        setpoints, duration = plan(paths, limits, self.cfg.sample_dt_s)
        if self._quiescent():
            self.world.place_grippers({a: w[-1] for a, w in paths.items()})
            self._skip(duration + self.cfg.settle_s)
            return MotionResult(
                True, False, duration + self.cfg.settle_s, self._poses(), {a: 0.0 for a in Arm}, detail or {}
            )
        with self.wall.timed("physics_s"):
            rep = self.world.track(
                setpoints, self.cfg.sample_dt_s, force_limit_n=force_limit, settle_s=self.cfg.settle_s
            )
        d = dict(detail or {})
        if rep.stopped_arm is not None:
            d["stopped_arm"] = rep.stopped_arm.value
        return MotionResult(
            rep.completed,
            rep.stopped_by_force,
            rep.duration_s,
            self._poses(),
            dict(rep.peak_force_n),
            d,
            stopped_arm=rep.stopped_arm,
        )

    def _paths(self, targets: Mapping[Arm, Pose | Sequence[Pose]]) -> dict[Arm, np.ndarray]:
        paths = {}
        for arm, t in targets.items():
            seq = [t] if isinstance(t, Pose) else list(t)
            if not seq:
                raise ValueError(f"{arm.value} arm: empty waypoint list")
            start = self.world.gripper_pose(arm)
            ways = [start] + [p.as_xyzyaw() for p in seq]
            # Unwrap yaw so the wrist takes the short way between waypoints.
            for k in range(1, len(ways)):
                ways[k][3] = ways[k - 1][3] + (ways[k][3] - ways[k - 1][3] + math.pi) % (2 * math.pi) - math.pi
            paths[arm] = np.array(ways)
        return paths

    async def move(
        self, targets: Mapping[Arm, Pose | Sequence[Pose]], speed: float | None = None, force_limit: float | None = None
    ) -> MotionResult:
        lim = self.cfg.limits
        if speed is not None:
            if speed <= 0:
                raise ValueError(f"speed must be positive, got {speed}")
            lim = MotionLimits(min(speed, lim.speed_mps * 4), lim.accel_mps2, lim.wrist_speed_rps)
        return await self.run(lambda: self._execute(self._paths(targets), force_limit, lim))

    async def home(self) -> MotionResult:
        """Both arms to their home poses in joint space (no Cartesian path to validate)."""
        g = self.world.cfg.gripper
        targets = {Arm.LEFT: Pose.top_down(g.home_left), Arm.RIGHT: Pose.top_down(g.home_right)}
        return await self.run(lambda: self._execute(self._paths(targets), None, self.cfg.limits, joint_space=True))

    def _rotate(self, arm: Arm, amplitude: float, cycles: int, frequency: float, radius: float) -> MotionResult:
        lim = self.cfg.limits
        # Peak wrist speed of a sinusoid is 2*pi*f*A: lower f until it fits the limit (as the controller would).
        f = min(frequency, lim.wrist_speed_rps / (2 * math.pi * max(amplitude, 1e-9)))
        start = self.world.gripper_pose(arm)
        yaw0 = start[3]
        pivot = start[:2] - radius * np.array([math.cos(yaw0), math.sin(yaw0)])
        duration = cycles / f
        t = np.arange(0.0, duration + 1e-9, self.cfg.sample_dt_s)
        theta = amplitude * np.sin(2 * math.pi * f * t)
        ang = yaw0 + theta
        sp = np.column_stack(
            [pivot[0] + radius * np.cos(ang), pivot[1] + radius * np.sin(ang), np.full_like(t, start[2]), ang]
        )
        extremes = [sp[int(np.argmax(theta))], sp[int(np.argmin(theta))]]
        for p in extremes:
            self.gate.check(arm, p)
        self.gate.check(arm, start)
        paths = {arm: sp}
        for other in Arm:
            if other is not arm:
                paths[other] = np.repeat(self.world.gripper_pose(other)[None, :], len(t), axis=0)
        with self.wall.timed("physics_s"):
            rep = self.world.track(paths, self.cfg.sample_dt_s, settle_s=self.cfg.settle_s)
        return MotionResult(
            rep.completed,
            rep.stopped_by_force,
            rep.duration_s,
            self._poses(),
            dict(rep.peak_force_n),
            {"frequency_hz": round(f, 4), "clamped": f < frequency},
        )

    async def rotate_wrist(
        self, arm: Arm, amplitude_rad: float, cycles: int, frequency_hz: float, radius_m: float = 0.0
    ) -> MotionResult:
        if amplitude_rad <= 0 or cycles <= 0 or frequency_hz <= 0:
            raise ValueError("amplitude, cycles and frequency must be positive")
        return await self.run(lambda: self._rotate(arm, amplitude_rad, cycles, frequency_hz, radius_m))

    # ------------------------------------------------------------------- jaws
    def _set_grip(self, arm: Arm, grip: Grip) -> None:
        try:
            self.world.set_grip(arm, grip)
        except GraspError:
            self.world.close_empty(arm)  # the jaws close on nothing, as real ones would
        self._commanded[arm] = grip
        self._wait(self.cfg.grip_time_s)

    async def set_grip(self, arm: Arm, grip: Grip) -> None:
        await self.run(lambda: self._set_grip(arm, grip))

    def _skip(self, seconds: float) -> None:
        """Let simulated time pass without physics (the world would not change)."""
        self._skipped_s += seconds
        self.wall.skipped_sim_s += seconds

    def _still(self) -> bool:
        """Whether time passing would change nothing: the grippers still, the cable at rest (held or not)."""
        c, w = self.cfg, self.world
        return w.grippers_speed() < c.quiescent_speed_mps and w.cable_at_rest(
            c.quiescent_speed_mps, c.quiescent_accel_mps2
        )

    def _wait(self, seconds: float) -> None:
        if seconds <= 0:
            return
        if self._quiescent():
            self._skip(seconds)
            return
        w = self.world
        end, still = w.time + seconds, 0
        with self.wall.timed("physics_s"):
            while w.time < end - 1e-9:
                w.advance(min(self.cfg.rest_check_s, end - w.time))
                still = still + 1 if self.cfg.skip_quiescent and self._still() else 0
                if still >= 2:
                    break
        if end - w.time > 1e-9:
            self._skip(end - w.time)

    async def wait(self, seconds: float) -> None:
        await self.run(lambda: self._wait(seconds))

    def add_idle_time(self, seconds: float) -> None:
        """Book standing-still time (perception compute) on the clock without stepping the physics."""
        if seconds < 0:
            raise ValueError("idle time cannot be negative")
        self._skipped_s += seconds

    def can_reach(self, arm: Arm, pose: Pose, path_from: Pose | None = None) -> bool:
        key = (arm, _pose_key(pose, self.cfg), None if path_from is None else _pose_key(path_from, self.cfg))
        known = self._reach_cache.get(key)
        if known is not None:
            return known
        try:
            if path_from is None:
                self.gate.kinematics[arm.value].check_target(np.asarray(pose.position), yaw=pose.yaw)
            else:
                probe = ReachGate(
                    self.gate.kinematics, self.gate.path_waypoints, strict_paths=self.gate.strict_paths
                )  # plan as the motion will be checked
                probe.check(arm, path_from.as_xyzyaw())
                probe.check(arm, pose.as_xyzyaw(), start=path_from.as_xyzyaw())
            ok = True
        except RobotFault:
            ok = False
        self._reach_cache[key] = ok
        return ok

    def _state(self) -> RobotState:
        return RobotState(
            self._poses(), dict(self._commanded), {a: self._holding(a) for a in Arm}, self.time_s, self._stationary()
        )

    async def state(self) -> RobotState:
        return await self.run(self._state)

    async def stop(self) -> None:
        await self.run(self.world.hold)

    async def reset(self) -> None:
        def _reset() -> None:
            self.world.hold()
            for arm in Arm:
                self._set_grip(arm, Grip.OPEN)

        await self.run(_reset)
        await self.home()


def _pose_key(pose: Pose, cfg: SimRobotConfig) -> tuple[int, int, int, int]:
    x, y, z = (round(v / cfg.reach_cache_m) for v in pose.position)
    return x, y, z, round((pose.yaw % (2 * math.pi)) / cfg.reach_cache_rad)


class SimCamera:
    """``DepthCamera`` over the renderer: exposes for ``capture_s`` on the robot's clock, only while stationary."""

    def __init__(self, robot: SimRobot, renderer: Renderer | None = None, cfg: SimCameraConfig | None = None) -> None:
        self.robot = robot
        w = robot.world.cfg
        self.renderer = renderer or Renderer(table=w.table, cable=w.cable)
        self.cfg = cfg or SimCameraConfig()
        # The latest few captures with the cable as it was, for the ground-truth side channel only.
        self.captures: dict[int, tuple[Capture, np.ndarray]] = {}
        self._next_id = 0

    def _capture(self) -> Observation:
        if not self.robot._stationary():
            raise CameraFault("structured-light capture needs a static scene, but a gripper is moving")
        self.robot._wait(self.cfg.capture_s)
        with self.robot.wall.timed("render_s"):
            cap = self.renderer.render_world(self.robot.world)
        fid = self._next_id
        self._next_id += 1
        self.captures[fid] = (cap, self.robot.world.cable_points().copy())
        for old in [k for k in self.captures if k < fid - 3]:
            del self.captures[old]
        return Observation(
            cap.depth, cap.gray, cap.points, cap.camera.intrinsics, cap.camera.T_base_camera, self.robot.time_s, fid
        )

    async def capture(self) -> Observation:
        return await self.robot.run(self._capture)


class SimGroundTruth:
    """The simulator's side channel (``GroundTruthSource``): topology, workspace facts and capture labels."""

    def __init__(self, robot: SimRobot, camera: SimCamera) -> None:
        self.robot = robot
        self.camera = camera

    def cable_points(self) -> np.ndarray:
        return self.robot.world.cable_points()

    def snapshot(self) -> dict[str, Any]:
        w = self.robot.world
        p = w.cable_points()
        topo = topology.analyze(p)
        t = w.cfg.table
        inside = (
            (p[:, 0] >= t.workspace_x_m[0])
            & (p[:, 0] <= t.workspace_x_m[1])
            & (p[:, 1] >= t.workspace_y_m[0])
            & (p[:, 1] <= t.workspace_y_m[1])
            & (p[:, 2] > -0.05)
        )
        cam = self.camera.renderer.camera
        boxes = []
        n = len(p)
        for a, b, _ in topo.intervals:
            seg = p[round(a * (n - 1)) : round(b * (n - 1)) + 1]
            uv, _ = cam.project(seg)
            boxes.append([float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())])
        return {
            **topo.to_dict(),
            "knot_boxes_px": boxes,
            "fraction_in_workspace": float(inside.mean()),
            "fell_off_table": bool((p[:, 2] < -0.05).any()),
        }

    def labels(self, obs: Observation) -> dict[str, Any]:
        held = self.camera.captures.get(obs.frame_id)
        if held is None:
            raise KeyError(f"frame {obs.frame_id} is no longer held by the simulated camera")
        cap, p = held
        return scene_labels(p, topology.analyze(p), cap, self.robot.world.cfg.cable)
