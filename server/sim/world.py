"""The simulated workspace: table, cable and two pinch-cage grippers, with motion, grasping and a sim clock."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from server.core import Arm, Grip, MotionResult
from server.sim.cable import TABLE_BIT, CableConfig, CableIndex, add_connectors, flexcomp_xml
from server.sim.curves import serpentine
from server.sim.grippers import (
    GripperConfig,
    GripperHandle,
    actuator_xml,
    equality_xml,
    gripper_xml,
)
from server.sim.torsion import TorsionConfig, TwistFriction


@dataclass(frozen=True)
class TableConfig:
    """A flat black table in the robot base frame (x forward, y left, z up); its top is z = 0."""

    x_range_m: tuple[float, float] = (0.0, 0.90)
    y_range_m: tuple[float, float] = (-0.70, 0.70)
    friction: float = 0.6
    # The region the camera sees and the arms reach; start states must lie wholly inside it.
    workspace_x_m: tuple[float, float] = (0.06, 0.84)
    workspace_y_m: tuple[float, float] = (-0.56, 0.56)
    floor_z_m: float = -0.75  # where cable that falls off the table lands (failure mode B)


@dataclass(frozen=True)
class WorldConfig:
    """Solver settings plus the configs of every part of the world."""

    cable: CableConfig = field(default_factory=CableConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    table: TableConfig = field(default_factory=TableConfig)
    torsion: TorsionConfig = field(default_factory=TorsionConfig)
    timestep_s: float = 0.0025  # with 5 ms contacts: 8/8 loose knots kept when pulled 2.52 m apart (4/8 at 3 ms)
    # Fast cable (a drop, a release from height) tunnels through itself at 3 ms: above this speed the world steps
    # at 1 ms with stiffer self-contact (measured: 8/8 drops from 1.5 m stay unknotted, 3/8 at 3 ms).
    fast_speed_mps: float = 1.0
    fast_timestep_s: float = 0.001
    fast_contact_solref: tuple[float, float] = (0.002, 1.0)
    mode_check_every: int = 5
    solver: str = "Newton"
    iterations: int = 50
    tolerance: float = 1e-6
    # Elliptic friction cones with impratio 10 stop the soft-contact creep of a resting cable (measured: the end of
    # a settled cable crept 18.7 mm in 3 s with pyramidal cones, 1.2 mm with these).
    cone: str = "elliptic"
    impratio: float = 10.0


CABLE_VERTICES_ENV = "SGTM_SIM_CABLE_VERTICES"


def world_config_from_env() -> WorldConfig:
    """The default world, with the cable's vertex count from ``SGTM_SIM_CABLE_VERTICES`` when it is set: a coarser
    cable halves a trial's physics for smoke tests of a deployment and for throughput work, but knots pulled tight
    slip through it (5 of 12 at 151 vertices), so protocol figures keep the default."""
    raw = os.environ.get(CABLE_VERTICES_ENV, "").strip()
    cfg = WorldConfig()
    if not raw:
        return cfg
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"{CABLE_VERTICES_ENV} must be a whole number of cable vertices, got {raw!r}") from None
    if not 11 <= n <= 1001:
        raise ValueError(f"{CABLE_VERTICES_ENV} must be between 11 and 1001, got {n}")
    return replace(cfg, cable=replace(cfg.cable, n_vertices=n))


@dataclass(frozen=True)
class WorldState:
    """A full snapshot: physics (with the rod's frame state) plus the grip modes and pinch targets."""

    physics: np.ndarray
    grips: dict[Arm, Grip]
    pinch_targets: dict[Arm, tuple[int, np.ndarray, int, np.ndarray]]
    steps: int = 0  # the step counter that paces the fast-mode and force checks
    fast: bool = False
    rings: dict[Arm, bool] = field(default_factory=dict)  # closed cage rings (a pinched plug has none)
    twist_friction: np.ndarray | None = None  # the twist joints' spin friction from the contacts (model data)


class GraspError(RuntimeError):
    """The gripper could not grasp: no cable inside its jaws."""


def build_model(cfg: WorldConfig) -> mujoco.MjModel:
    """Compile the world model from its config."""
    t = cfg.table
    cx, cy = (t.x_range_m[0] + t.x_range_m[1]) / 2, (t.y_range_m[0] + t.y_range_m[1]) / 2
    hx, hy = (t.x_range_m[1] - t.x_range_m[0]) / 2, (t.y_range_m[1] - t.y_range_m[0]) / 2
    arms = list(Arm)
    xml = f"""
<mujoco model="sgtm_workspace">
  <option timestep="{cfg.timestep_s}" integrator="discrete" solver="{cfg.solver}" tolerance="{cfg.tolerance}"
          iterations="{cfg.iterations}" cone="{cfg.cone}" impratio="{cfg.impratio}"/>
  <option><flag filterparent="disable"/></option>
  <visual><global offwidth="1280" offheight="960"/></visual>
  <worldbody>
    <geom name="table" type="box" pos="{cx} {cy} -0.02" size="{hx} {hy} 0.02" friction="{t.friction} 0.005 0.0001"
          solref="{cfg.cable.contact_solref[0]} 1" solimp="0.99 0.9999 0.001"
          contype="{TABLE_BIT}" conaffinity="{TABLE_BIT}" rgba="0.05 0.05 0.05 1"/>
    <geom name="floor" type="plane" pos="0 0 {t.floor_z_m}" size="3 3 0.1" contype="{TABLE_BIT}"
          conaffinity="{TABLE_BIT}" rgba="0.3 0.3 0.3 1"/>
    {flexcomp_xml(cfg.cable, z0=0.05)}
    {"".join(gripper_xml(a, cfg.gripper) for a in arms)}
  </worldbody>
  <equality>{"".join(equality_xml(a, "cable_0", "cable_twist_0") for a in arms)}</equality>
  <actuator>{"".join(actuator_xml(a, cfg.gripper) for a in arms)}</actuator>
</mujoco>"""
    spec = mujoco.MjSpec.from_string(xml)
    add_connectors(spec, cfg.cable)
    return spec.compile()


class World:
    """One simulated workspace. Not thread-safe: one owner steps it (the robot adapter runs it off the loop)."""

    STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION | mujoco.mjtState.mjSTATE_PLASTIC
    RING_PARK_OFFSET = np.array([0.0, 0.0, 20.0])

    def __init__(self, cfg: WorldConfig | None = None) -> None:
        self.cfg = cfg or WorldConfig()
        self.model = build_model(self.cfg)
        self.data = mujoco.MjData(self.model)
        self.cable = CableIndex(self.model, self.cfg.cable)
        self.torsion = TwistFriction(self.model, self.cable, self.cfg.cable, self.cfg.torsion)
        self.grippers = {a: GripperHandle(self.model, a) for a in Arm}
        self.grips: dict[Arm, Grip] = {a: Grip.OPEN for a in Arm}
        self._ring_pos = {a: self.model.geom_pos[h.ring_geoms].copy() for a, h in self.grippers.items()}
        self._flex_solref = self.model.flex_solref.copy()
        self._fast = False
        self._steps = 0
        self._rings: dict[Arm, bool] = {}
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Cable in a flat serpentine on the table, grippers open at home."""
        mujoco.mj_resetData(self.model, self.data)
        self.model.dof_frictionloss[self.cable.twist_dof_adr] = 0.0
        self._set_fast(False)
        for arm in Arm:
            self._set_grip_raw(arm, Grip.OPEN)
        c, t = self.cfg.cable, self.cfg.table
        center = ((t.workspace_x_m[0] + t.workspace_x_m[1]) / 2, (t.workspace_y_m[0] + t.workspace_y_m[1]) / 2)
        width = 0.8 * (t.workspace_y_m[1] - t.workspace_y_m[0])
        pts = serpentine(c.length_m, c.n_vertices, center, width, z_m=c.radius_m)
        self.set_cable(pts)
        self.teleport_grippers_home()

    def teleport_grippers_home(self) -> None:
        """Put both grippers at home with zero velocity (only for resets; motions go through actuators)."""
        g = self.cfg.gripper
        self.place_grippers({Arm.LEFT: np.array([*g.home_left, 0.0]), Arm.RIGHT: np.array([*g.home_right, 0.0])})

    def place_grippers(self, poses: dict[Arm, np.ndarray]) -> None:
        """Put grippers at (x, y, z, yaw) poses at rest (scene setup only; motions go through actuators)."""
        for arm, pose in poses.items():
            h = self.grippers[arm]
            q = np.asarray(pose, dtype=np.float64)
            self.data.qpos[h.qpos_adr] = q
            self.data.qvel[h.dof_adr] = 0.0
            self.data.ctrl[h.act_ids] = q
        mujoco.mj_forward(self.model, self.data)

    def set_cable(self, points: np.ndarray) -> None:
        """Place the cable on a polyline (N x 3), at rest, and recompute derived quantities."""
        self.cable.set_positions(self.data, points)
        mujoco.mj_forward(self.model, self.data)

    def cable_points(self) -> np.ndarray:
        return self.cable.positions(self.data)

    @property
    def time(self) -> float:
        """Simulated clock in seconds."""
        return float(self.data.time)

    def save_state(self) -> WorldState:
        size = mujoco.mj_stateSize(self.model, self.STATE_SPEC)
        buf = np.empty(size, dtype=np.float64)
        mujoco.mj_getState(self.model, self.data, buf, self.STATE_SPEC)
        targets = {
            a: (
                int(self.model.eq_obj2id[h.eq_id]),
                self.model.eq_data[h.eq_id].copy(),
                int(self.model.eq_obj1id[h.twist_eq_id]),
                self.model.eq_data[h.twist_eq_id].copy(),
            )
            for a, h in self.grippers.items()
        }
        return WorldState(
            physics=buf,
            grips=dict(self.grips),
            pinch_targets=targets,
            steps=self._steps,
            fast=self._fast,
            rings=dict(self._rings),
            twist_friction=self.model.dof_frictionloss[self.cable.twist_dof_adr].copy(),
        )

    def restore_state(self, state: WorldState) -> None:
        for arm, (body, eq_data, joint, twist_data) in state.pinch_targets.items():
            h = self.grippers[arm]
            self.model.eq_obj2id[h.eq_id] = body
            self.model.eq_data[h.eq_id] = eq_data
            self.model.eq_obj1id[h.twist_eq_id] = joint
            self.model.eq_data[h.twist_eq_id] = twist_data
        for arm, grip in state.grips.items():
            self._set_ring(arm, state.rings.get(arm, grip is not Grip.OPEN))
            self.grips[arm] = grip
        mujoco.mj_setState(self.model, self.data, state.physics, self.STATE_SPEC)
        if state.twist_friction is not None:
            self.model.dof_frictionloss[self.cable.twist_dof_adr] = state.twist_friction
        self._set_fast(state.fast)
        self._steps = state.steps
        mujoco.mj_forward(self.model, self.data)

    # --------------------------------------------------------------- stepping
    def _set_fast(self, fast: bool) -> None:
        if fast == self._fast:
            return
        c = self.cfg
        self.model.opt.timestep = c.fast_timestep_s if fast else c.timestep_s
        self.model.flex_solref[:] = c.fast_contact_solref if fast else self._flex_solref
        self._fast = fast

    def cable_speed(self) -> float:
        """Largest vertex speed component of the cable (m/s)."""
        return float(np.abs(self.data.qvel[self.cable.vel_idx]).max())

    def grippers_speed(self) -> float:
        """Largest joint speed of either gripper's x, y, z slides (m/s) and wrist (rad/s)."""
        return float(max(np.abs(self.data.qvel[h.dof_adr]).max() for h in self.grippers.values()))

    def cable_at_rest(self, speed_mps: float, accel_mps2: float) -> bool:
        """Whether the cable is still and in equilibrium: every vertex slower than ``speed_mps`` and accelerating
        less than ``accel_mps2``. Speed alone is not enough: just after the jaws open, a cable that was held up or
        stretched is still at that instant but not at rest (gravity and its elasticity act on it)."""
        if self.cable_speed() >= speed_mps:
            return False
        mujoco.mj_forward(self.model, self.data)
        return float(np.abs(self.data.qacc[self.cable.vel_idx]).max()) < accel_mps2

    def advance(self, duration_s: float, on_step: Callable[[], bool] | None = None) -> bool:
        """Simulate ``duration_s`` of time, switching to the fine timestep while the cable moves fast.

        ``on_step`` is called every ``mode_check_every`` steps; returning True stops early (returns True).
        """
        end = self.data.time + duration_s - 1e-12
        every = self.cfg.mode_check_every
        while self.data.time < end:
            # The step counter runs across calls, so short calls (one setpoint sample) still get checked.
            if self._steps % every == 0:
                self._set_fast(self.cable_speed() > self.cfg.fast_speed_mps)
                self.torsion.update(self.model, self.data)
                if on_step is not None and on_step():
                    return True
            # Step in one call up to the next check (or the end): the same steps, less Python per step.
            to_end = max(1, math.ceil((end - self.data.time) / self.model.opt.timestep - 1e-9))
            n = min(every - self._steps % every, to_end)
            mujoco.mj_step(self.model, self.data, nstep=n)
            self._steps += n
        return False

    def settle(self, duration_s: float) -> None:
        """Let the world evolve with the current actuator targets."""
        self.advance(duration_s)

    def step(self, n: int = 1) -> None:
        """Raw physics steps at the current timestep (benchmarks and tests)."""
        mujoco.mj_step(self.model, self.data, nstep=n)

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())

    # ---------------------------------------------------------------- grasping
    def gripper_pose(self, arm: Arm) -> np.ndarray:
        return self.grippers[arm].pose(self.data)

    def nearest_vertex(self, point: np.ndarray) -> tuple[int, float]:
        """Index of the cable vertex nearest a world point, and its distance."""
        d = np.linalg.norm(self.cable_points() - np.asarray(point)[None, :], axis=1)
        i = int(np.argmin(d))
        return i, float(d[i])

    def vertex_at(self, s: float) -> int:
        """Vertex index at normalised arclength s in [0, 1] (0 = the USB-A end)."""
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"arclength fraction must be in [0, 1], got {s}")
        return round(s * (self.cable.n - 1))

    def cable_tangent(self, i: int) -> np.ndarray:
        p = self.cable_points()
        a, b = max(i - 1, 0), min(i + 1, self.cable.n - 1)
        t = p[b] - p[a]
        return t / (np.linalg.norm(t) + 1e-12)

    def on_plug(self, i: int) -> bool:
        """Whether vertex ``i`` carries a plug sphere."""
        c = self.cfg.cable.connectors
        return i < c[0].n_vertices or i >= self.cable.n - c[1].n_vertices

    def set_grip(self, arm: Arm, grip: Grip) -> None:
        """Switch a gripper's mode. CAGE and PINCH need the cable between the jaws (else GraspError).

        Jaws closing on a rigid plug cannot cage it, and pinch it without the ring (whose capsules would start
        inside the plug): a PINCH there holds, a CAGE holds nothing.
        """
        if grip is not Grip.OPEN:
            i = self._check_cable_in_jaws(arm)
            if self.on_plug(i):
                if grip is Grip.CAGE:
                    raise GraspError(f"{arm.value} gripper: a plug cannot be caged")
                self._set_grip_raw(arm, Grip.PINCH)
                self._set_ring(arm, False)
                return
        self._set_grip_raw(arm, grip)

    def _check_cable_in_jaws(self, arm: Arm) -> int:
        tcp = self.data.site_xpos[self.grippers[arm].site_id]
        i, dist = self.nearest_vertex(tcp)
        reach = self.cfg.gripper.ring_half_size_m + self.cfg.cable.spacing_m / 2
        if dist > reach:
            raise GraspError(f"{arm.value} gripper: nearest cable is {dist * 1000:.1f} mm from the jaws")
        return i

    def close_empty(self, arm: Arm) -> None:
        """Close the jaws on no cable (a missed grasp): the ring closes, nothing is held."""
        self._set_grip_raw(arm, Grip.OPEN)
        self._set_ring(arm, True)
        self.grips[arm] = Grip.CAGE

    def _set_ring(self, arm: Arm, closed: bool) -> None:
        """Close the cage ring, or park its capsules far above the jaws.

        MuJoCo filters geom-flex collision candidates at compile time, so changing contype at run time does not
        switch flex contacts; relocating the capsules does.
        """
        ids = self.grippers[arm].ring_geoms
        self.model.geom_pos[ids] = self._ring_pos[arm] + (0.0 if closed else self.RING_PARK_OFFSET)
        self._rings[arm] = closed

    def _set_grip_raw(self, arm: Arm, grip: Grip) -> None:
        h = self.grippers[arm]
        m, d = self.model, self.data
        self._set_ring(arm, grip is not Grip.OPEN)
        if grip is Grip.PINCH:
            i = self._check_cable_in_jaws(arm)
            body = int(self.cable.body_ids[i])
            # Anchor at the vertex's current offset in the wrist frame, so pinching causes no jump.
            xmat = d.xmat[h.body_id].reshape(3, 3)
            offset = xmat.T @ (d.xpos[body] - d.xpos[h.body_id])
            m.eq_obj2id[h.eq_id] = body
            m.eq_data[h.eq_id, 0:3] = offset
            m.eq_data[h.eq_id, 3:6] = 0.0
            d.eq_active[h.eq_id] = 1
            self._couple_twist(arm, i)
            d.eq_active[h.twist_eq_id] = 1
        else:
            d.eq_active[h.eq_id] = 0
            d.eq_active[h.twist_eq_id] = 0
        self.grips[arm] = grip

    def grasp(
        self,
        arm: Arm,
        grip: Grip,
        *,
        s: float | None = None,
        point: np.ndarray | None = None,
        speed_mps: float = 0.3,
        approach_m: float = 0.05,
    ) -> MotionResult:
        """Move a gripper onto the cable and close it: at arclength fraction ``s`` or nearest ``point``.

        The gripper comes down from ``approach_m`` above, jaws aligned with the cable (passage axis along the
        local tangent), then switches to ``grip``.
        """
        if (s is None) == (point is None):
            raise ValueError("give exactly one of s (arclength fraction) or point")
        i = self.vertex_at(s) if s is not None else self.nearest_vertex(np.asarray(point, dtype=float))[0]
        target = self.cable_points()[i]
        t = self.cable_tangent(i)
        yaw = float(np.arctan2(t[1], t[0]) - np.pi / 2)
        yaw = (yaw + np.pi / 2) % np.pi - np.pi / 2  # the ring is symmetric: the smaller wrist turn
        above = np.array([*target[:2], target[2] + approach_m, yaw])
        r1 = self.move({arm: above}, speed_mps)
        r2 = self.move({arm: np.array([*target, yaw])}, min(speed_mps, 0.15))
        self.set_grip(arm, grip)
        return MotionResult(
            True,
            False,
            r1.duration_s + r2.duration_s,
            peak_force_n={a: max(r1.peak_force_n[a], r2.peak_force_n[a]) for a in Arm},
        )

    def _couple_twist(self, arm: Arm, i: int) -> None:
        """Hold the twist of the pinched edge; tie it to the wrist angle while that edge is near vertical, where
        the wrist axis and the cable axis coincide. Re-evaluated before every motion, keeping the twist continuous.
        """
        h = self.grippers[arm]
        m, d = self.model, self.data
        k = min(i, self.cable.n - 2)
        wrist_q = float(d.qpos[h.qpos_adr[3]])
        p = self.cable_points()
        tangent = (p[k + 1] - p[k]) / (np.linalg.norm(p[k + 1] - p[k]) + 1e-12)
        gain = float(np.sign(tangent[2])) if abs(tangent[2]) > 0.7 else 0.0
        m.eq_obj1id[h.twist_eq_id] = int(self.cable.twist_joint_ids[k])
        m.eq_data[h.twist_eq_id, :5] = 0.0
        m.eq_data[h.twist_eq_id, 0] = float(d.qpos[self.cable.twist_qpos_adr[k]]) - gain * wrist_q
        m.eq_data[h.twist_eq_id, 1] = gain

    def pinched_vertex(self, arm: Arm) -> int | None:
        """Index of the vertex a pinching gripper holds, or None."""
        if self.grips[arm] is not Grip.PINCH:
            return None
        body = int(self.model.eq_obj2id[self.grippers[arm].eq_id])
        return int(np.nonzero(self.cable.body_ids == body)[0][0])

    # -------------------------------------------------------------- force load
    def gripper_load(self, arm: Arm) -> np.ndarray:
        """The cable's force on a gripper (world frame, N): ring contacts plus the pinch constraint force."""
        m, d = self.model, self.data
        h = self.grippers[arm]
        total = np.zeros(3)
        if d.ncon:
            geoms = d.contact.geom[: d.ncon]
            hits = np.nonzero(np.isin(geoms, h.ring_geoms).any(axis=1))[0]
            f6 = np.zeros(6)
            for c in hits:
                mujoco.mj_contactForce(m, d, int(c), f6)
                frame = d.contact.frame[c].reshape(3, 3)
                f = frame.T @ f6[:3]  # force of geom1 on geom2
                total += f if geoms[c, 1] in h.ring_geoms else -f
        if d.eq_active[h.eq_id]:
            rows = np.nonzero((d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id == h.eq_id))[0]
            if rows.size == 3:
                total += d.efc_force[rows]
        return total

    # ------------------------------------------------------------------ motion
    def set_target(self, arm: Arm, target: np.ndarray) -> None:
        """Set the actuator setpoint (x, y, z, yaw) of a gripper."""
        self.data.ctrl[self.grippers[arm].act_ids] = np.asarray(target, dtype=np.float64)

    def track(
        self,
        setpoints: dict[Arm, np.ndarray],
        sample_dt_s: float,
        force_limit_n: float | None = None,
        settle_s: float = 0.15,
    ) -> MotionResult:
        """Follow per-arm setpoint sequences (T x 4: x, y, z, yaw) sampled every ``sample_dt_s``.

        With a force limit the motion stops, holding position, when the cable's load on either gripper exceeds it
        (the stand-in for the YuMi's torque-limit stop).
        """
        t0 = self.time
        lengths = {len(v) for v in setpoints.values()}
        if len(lengths) != 1:
            raise ValueError("all arms need the same number of setpoints")
        n_samples = lengths.pop()
        peak = {a: 0.0 for a in Arm}
        tripped: list[Arm] = []

        def over_limit() -> bool:
            for arm in setpoints:
                f = float(np.linalg.norm(self.gripper_load(arm)))
                peak[arm] = max(peak[arm], f)
                if force_limit_n is not None and f > force_limit_n:
                    tripped.append(arm)
                    return True
            return False

        check = over_limit if force_limit_n is not None else None
        for arm in setpoints:
            v = self.pinched_vertex(arm)
            if v is not None:
                self._couple_twist(arm, v)
        for i in range(n_samples):
            for arm, sp in setpoints.items():
                self.set_target(arm, sp[i])
            if self.advance(sample_dt_s, check):
                self.hold()
                return MotionResult(False, True, self.time - t0, peak_force_n=peak, stopped_arm=tripped[0])
        self.settle(settle_s)
        return MotionResult(True, False, self.time - t0, peak_force_n=peak)

    def hold(self) -> None:
        """Freeze every gripper where it is (a safe stop)."""
        for arm, h in self.grippers.items():
            self.set_target(arm, self.data.qpos[h.qpos_adr])
            self.data.qvel[h.dof_adr] = 0.0

    def move(
        self,
        targets: dict[Arm, np.ndarray],
        speed_mps: float = 0.3,
        force_limit_n: float | None = None,
        wrist_speed_rps: float = 6.0,
    ) -> MotionResult:
        """Linear synchronized motion of the given grippers to (x, y, z[, yaw]) targets at a TCP speed."""
        start = {a: self.gripper_pose(a) for a in targets}
        goal = {}
        for a, t in targets.items():
            t = np.asarray(t, dtype=np.float64)
            goal[a] = t if t.shape == (4,) else np.array([*t[:3], start[a][3]])
        duration = max(
            max(np.linalg.norm(goal[a][:3] - start[a][:3]) / speed_mps for a in targets),
            max(abs(goal[a][3] - start[a][3]) / wrist_speed_rps for a in targets),
            self.model.opt.timestep,
        )
        sample_dt = 0.01
        n = max(2, int(np.ceil(duration / sample_dt)) + 1)
        u = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, n))  # smooth start and stop
        setpoints = {a: start[a][None, :] + u[:, None] * (goal[a] - start[a])[None, :] for a in targets}
        return self.track(setpoints, sample_dt, force_limit_n=force_limit_n)
