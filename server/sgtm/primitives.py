"""The five SGTM manipulation primitives (paper §IV-B), on the robot protocol only, so they run unchanged on the
simulator and the YuMi. Each is ``async def (ctx, params) -> PrimitiveOutcome``; parameters live in ``SGTMConfig``.

Grasps come from the analytic planner on the latest frame. Physical tracing captures after every segment and
asks the stop condition; everything else is open loop, as in the paper.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np

from server.robot.types import Arm, Grip, Pose
from server.sgtm.context import TrialContext
from server.sgtm.events import StopChecked
from server.sgtm.grasp_planner import Grasp, NoGrasp, jaw_yaw, plan_grasp, strand_pixels
from server.vision import stop_condition
from server.vision.frame import Frame
from server.vision.percept import KnotDetection, StopDecision, TraceResult


class Outcome(enum.StrEnum):
    OK = "ok"
    NO_GRASP = "no_grasp"  # the planner found nothing graspable
    GRASP_MISSED = "grasp_missed"  # the jaws closed on no cable
    FORCE_STOP = "force_stop"  # the load passed the force limit: stopped and reset (dual-cage)
    KNOT_FOUND = "knot_found"  # tracing stopped at a knot; the arms still hold the cable
    ENDPOINT_REACHED = "endpoint_reached"  # tracing reached the far end: the cable is verified untangled
    TRACE_LOST = "trace_lost"  # tracing ran past the cable's length without seeing the end
    FAULT = "fault"  # a robot fault (set by the runner)
    TIMEOUT = "timeout"  # the trial clock ran out during the primitive (set by the runner)
    CANCELLED = "cancelled"  # an operator cancelled the trial during the primitive (set by the runner)


FAILED = {Outcome.NO_GRASP, Outcome.GRASP_MISSED, Outcome.FAULT}


@dataclass
class PrimitiveOutcome:
    status: Outcome
    detail: dict = field(default_factory=dict)


@dataclass
class Scene:
    """The frame a primitive was chosen on: the planner's input."""

    frame: Frame
    mask: np.ndarray
    endpoints_px: tuple[tuple[float, float], ...] = ()  # detected endpoints: the jaws keep off their plugs


# --------------------------------------------------------------------------- helpers
def _up(point: np.ndarray, dz: float) -> np.ndarray:
    """A point ``dz`` above another."""
    return np.asarray(point, dtype=np.float64) + np.array([0.0, 0.0, dz])


def _other(arm: Arm) -> Arm:
    return Arm.RIGHT if arm is Arm.LEFT else Arm.LEFT


def _px_along(trace: TraceResult | None, start: tuple[float, float], n_px: int) -> tuple[float, float]:
    """The pixel ``n_px`` along a visual trace from its endpoint (the endpoint itself without a trace)."""
    if trace is None or len(trace.path) == 0:
        return start
    k = max(0, min(n_px, len(trace.path) - 5))  # short of the crossing the trace stopped at
    return (float(trace.path[k][0]), float(trace.path[k][1]))


def _metres_per_px(frame: Frame) -> float:
    cam = frame.camera
    z = float(cam.T_base_camera[2, 3])
    return z / cam.fx


def _choose_arm(ctx: TrialContext, g: Grasp, prefer: Arm | None = None) -> Arm:
    """The arm that can reach the grasp: the one on its side of the robot first."""
    first = prefer or (Arm.LEFT if g.point[1] >= 0 else Arm.RIGHT)
    for arm in (first, _other(first)):
        if ctx.robot.can_reach(arm, Pose.top_down(_up(g.point, ctx.cfg.grasp.approach_m), g.yaw)) and \
                ctx.robot.can_reach(arm, Pose.top_down(g.point, g.yaw)):
            return arm
    return first  # the move itself raises the typed fault


async def grasp(ctx: TrialContext, arm: Arm, g: Grasp, grip: Grip) -> bool:
    """Come down on a planned grasp and close the jaws; True if cable is between them."""
    gc = ctx.cfg.grasp
    above = Pose.top_down(g.point + np.array([0.0, 0.0, gc.approach_m]), g.yaw)
    await ctx.robot.set_grip(arm, Grip.OPEN)
    await ctx.robot.move({arm: above}, speed=ctx.cfg.free_speed_mps)
    await ctx.robot.move({arm: Pose.top_down(g.point, g.yaw)}, speed=gc.approach_speed_mps)
    await ctx.robot.set_grip(arm, grip)
    return (await ctx.robot.state()).holding[arm]


async def release_all(ctx: TrialContext, lift_m: float = 0.05) -> None:
    """Open both jaws, back off upward, go home (out of the cable's way and mostly out of view)."""
    robot = ctx.robot
    for arm in Arm:
        await robot.set_grip(arm, Grip.OPEN)
    st = await robot.state()
    up = {a: p.with_position(_up(np.asarray(p.position), lift_m)) for a, p in st.poses.items()}
    await robot.move(up, speed=ctx.cfg.free_speed_mps)
    await robot.wait(0.5)
    await robot.home()


def reachable(ctx: TrialContext, g: Grasp, arm: Arm | None = None) -> bool:
    """The planner's IK check: some arm (or ``arm``) reaches the grasp and the approach above it."""
    above = Pose.top_down(_up(g.point, ctx.cfg.grasp.approach_m), g.yaw)
    at = Pose.top_down(g.point, g.yaw)
    return any(ctx.robot.can_reach(a, above) and ctx.robot.can_reach(a, at) for a in ([arm] if arm else Arm))


def plan(ctx: TrialContext, scene: Scene, px: tuple[float, float], avoid: tuple = (), wide: bool = False) -> Grasp:
    """A reachable grasp near ``px`` on the scene's frame; ``wide`` widens the search when any cable point will
    do. Raises ``NoGrasp``."""
    gc = ctx.cfg.grasp
    try:
        g = plan_grasp(scene.frame, scene.mask, px, gc, avoid=avoid, cable_radius_m=ctx.cable_radius_m,
                       keep_off_px=scene.endpoints_px)
    except NoGrasp:
        if not wide:
            raise
        g = plan_grasp(scene.frame, scene.mask, px, replace(gc, search_m=gc.wide_search_m), avoid=avoid,
                       cable_radius_m=ctx.cable_radius_m, keep_off_px=scene.endpoints_px, max_px=60.0)
    if not reachable(ctx, g):
        raise NoGrasp(f"grasp at ({g.point[0]:.3f}, {g.point[1]:.3f}) m is outside both arms' reach")
    return g


# --------------------------------------------------------------------------- Reidemeister move
@dataclass
class ReidemeisterParams:
    endpoints: tuple[tuple[float, float], tuple[float, float]]
    traces: tuple[TraceResult | None, TraceResult | None] = (None, None)

    def to_dict(self) -> dict:
        return {"endpoints": [[round(v, 1) for v in p] for p in self.endpoints]}


async def reidemeister(ctx: TrialContext, scene: Scene, params: ReidemeisterParams) -> PrimitiveOutcome:
    """Pinch both endpoints and pull them ``separation_m`` apart toward opposite ends of the workspace."""
    c = ctx.cfg.reidemeister
    inset = int(ctx.cfg.shake.endpoint_inset_m / _metres_per_px(scene.frame))
    g0 = plan(ctx, scene, _px_along(params.traces[0], params.endpoints[0], inset))
    g1 = plan(ctx, scene, _px_along(params.traces[1], params.endpoints[1], inset), avoid=(g0.point,))
    left, right = (g0, g1) if g0.point[1] >= g1.point[1] else (g1, g0)
    for arm, g in ((Arm.LEFT, left), (Arm.RIGHT, right)):
        if not await grasp(ctx, arm, g, Grip.PINCH):
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    y = min(c.separation_m / 2, c.y_limit_m)
    lift = {a: Pose.top_down(_up(g.point, c.lift_m), g.yaw) for a, g in ((Arm.LEFT, left), (Arm.RIGHT, right))}
    await ctx.robot.move(lift, speed=c.speed_mps, force_limit=c.force_limit_n)
    res = await ctx.robot.move({Arm.LEFT: Pose.top_down((c.x_m, y, c.lift_m)),
                                Arm.RIGHT: Pose.top_down((c.x_m, -y, c.lift_m))}, speed=c.speed_mps,
                               force_limit=c.force_limit_n)
    st = await ctx.robot.state()
    apart = float(np.linalg.norm(np.subtract(st.poses[Arm.LEFT].position, st.poses[Arm.RIGHT].position)))
    # Lay the ends down inside the camera's view (1.2 m apart reaches past it).
    await ctx.robot.move({Arm.LEFT: Pose.top_down((c.x_m, c.place_y_m, c.place_z_m)),
                          Arm.RIGHT: Pose.top_down((c.x_m, -c.place_y_m, c.place_z_m))}, speed=c.speed_mps,
                         force_limit=c.force_limit_n)
    await release_all(ctx)
    return PrimitiveOutcome(Outcome.OK, {"grasps": [left.to_dict(), right.to_dict()],
                                         "pull_s": round(res.duration_s, 2), "pulled_apart_m": round(apart, 3),
                                         "stopped_by_force": res.stopped_by_force})


# --------------------------------------------------------------------------- shake
@dataclass
class ShakeParams:
    source: str  # centroid | random | endpoint | recovery
    px: tuple[float, float]
    trace: TraceResult | None = None

    def to_dict(self) -> dict:
        return {"source": self.source, "px": [round(v, 1) for v in self.px]}


async def shake(ctx: TrialContext, scene: Scene, params: ShakeParams) -> PrimitiveOutcome:
    """Pinch, lift 0.7 m, rotate the wrist 3 x 2 rad at 1.5 Hz on a 0.1 m radius, drop (paper §IV-B)."""
    c = ctx.cfg.shake
    px = params.px
    if params.source == "endpoint":
        px = _px_along(params.trace, px, int(c.endpoint_inset_m / _metres_per_px(scene.frame)))
    g = plan(ctx, scene, px, wide=True)
    arm = _choose_arm(ctx, g)
    if not await grasp(ctx, arm, g, Grip.PINCH):
        await release_all(ctx)
        return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    side = 1.0 if arm is Arm.LEFT else -1.0
    await ctx.robot.move({arm: [Pose.top_down(_up(g.point, 0.1), g.yaw),
                                Pose.top_down((c.station_xy_m[0], side * c.station_xy_m[1], c.lift_m), 0.0)]},
                         speed=c.lift_speed_mps)
    res = await ctx.robot.rotate_wrist(arm, c.amplitude_rad, c.cycles, c.frequency_hz, c.radius_m)
    await ctx.robot.move({arm: Pose.top_down((c.drop_xy_m[0], -side * c.drop_xy_m[1], c.drop_z_m), 0.0)},
                         speed=c.lift_speed_mps)
    await release_all(ctx)
    return PrimitiveOutcome(Outcome.OK, {"arm": arm.value, "grasp": g.to_dict(), **res.detail})


# --------------------------------------------------------------------------- physical tracing
@dataclass
class TraceParams:
    endpoint_px: tuple[float, float]
    trace: TraceResult | None
    from_endpoint: bool = False  # start at the endpoint, not at visual tracing's grasp point

    def to_dict(self) -> dict:
        d = {"endpoint_px": [round(v, 1) for v in self.endpoint_px]}
        if self.trace is not None:
            d["grasp_px"] = [round(v, 1) for v in self.trace.grasp_px]
            d["trace_end"] = self.trace.end.value
        return d


def _path_length_m(trace: TraceResult | None, upto_px: tuple[float, float], m_per_px: float) -> float:
    if trace is None or len(trace.path) < 2:
        return 0.0
    d = np.linalg.norm(trace.path - np.asarray(upto_px), axis=1)
    k = int(np.argmin(d))
    return float(np.linalg.norm(np.diff(trace.path[: k + 1], axis=0), axis=1).sum()) * m_per_px


async def _regrasp_on_table(ctx: TrialContext, slider: Arm, puller: Arm, s_home: np.ndarray, yaw: float,
                            front: np.ndarray, max_behind: float) -> tuple[float, float] | None:
    """Bring the pulling arm back toward the sliding arm: lay the held stretch on the table, re-grasp it
    ``regrasp_m`` behind the sliding arm (planned on a fresh frame, on the straight stretch between the arms),
    and lift back to the dangle height. Returns the pulling arm's new distance behind the sliding arm and the
    slack that leaves in the held stretch, or None if the grasp missed."""
    c = ctx.cfg.tracing
    robot = ctx.robot
    st = await robot.state()
    # Lay the sliding arm's end down first, then the held stretch swung sideways: the untraced cable that hangs
    # from the sliding arm (often leaning back under the held stretch) then lies apart from the stretch.
    s_low = st.poses[slider].with_position(np.array([*st.poses[slider].position[:2], c.table_z_m]))
    side = np.array([-front[1], front[0], 0.0])
    p_now = np.asarray(st.poses[puller].position)
    if abs(p_now[0] + side[0] * c.regrasp_swing_m - 0.4) > abs(p_now[0] - side[0] * c.regrasp_swing_m - 0.4):
        side = -side  # swing toward the middle of the workspace first, where both arms reach
    p_low = st.poses[puller].with_position(np.array([*p_now[:2], c.table_z_m]))
    options = [(sw, fw) for fw in (0.0, 0.1, 0.2) for sw in (c.regrasp_swing_m, -c.regrasp_swing_m, 0.0)]
    for swing, forward in options:
        xy = p_now[:2] + swing * side[:2] + forward * front[:2]
        cand = st.poses[puller].with_position(np.array([*xy, c.table_z_m]))
        if robot.can_reach(puller, cand):
            p_low = cand
            break
    await robot.move({slider: s_low}, speed=2 * c.pull_speed_mps)
    await robot.move({puller: p_low}, speed=2 * c.pull_speed_mps)
    low = {slider: s_low, puller: p_low}
    await robot.set_grip(puller, Grip.OPEN)
    up = low[puller].with_position(_up(np.asarray(low[puller].position), ctx.cfg.grasp.approach_m))
    await robot.move({puller: up}, speed=ctx.cfg.free_speed_mps)
    await robot.wait(c.regrasp_settle_s)
    frame, _ = await ctx.observe("regrasp")
    s_pos = np.asarray(low[slider].position)
    mask = ctx.perception.mask(frame)
    # The stretch just laid down runs straight from under the pulling arm's jaws to the sliding arm's: take the
    # cable in that corridor, lying on the table (not on another strand), nearest the target.
    p_pos = np.asarray(low[puller].position)
    valid = mask & (frame.depth > 0)
    pts = frame.points[valid].astype(np.float64)
    vs, us = np.nonzero(valid)
    axis = (p_pos[:2] - s_pos[:2]) / max(float(np.linalg.norm(p_pos[:2] - s_pos[:2])), 1e-9)
    rel = pts[:, :2] - s_pos[:2]
    along = rel @ axis
    off = np.abs(rel[:, 0] * axis[1] - rel[:, 1] * axis[0])
    span = float(np.linalg.norm(p_pos[:2] - s_pos[:2]))
    ok = (off < c.regrasp_corridor_m) & (along > 0.1) & (along < span - 0.05) & (pts[:, 2] < 3 * ctx.cable_radius_m)
    # Prefer pixels connected (by depth continuity) to the cable under the pulling arm's jaws: that is the stretch.
    (pu, pv), _ = frame.camera.project(p_pos)
    if len(us):
        k0 = int(np.argmin(np.hypot(us - pu, vs - pv)))
        strand = strand_pixels(frame, valid, (int(us[k0]), int(vs[k0])), int(span / _metres_per_px(frame)) + 20,
                               ctx.cfg.grasp.strand_step_m)
        on = np.zeros(valid.shape, bool)
        on[strand[:, 0], strand[:, 1]] = True
        connected = ok & on[vs, us]
        if connected.any():
            ok = connected
    if not ok.any():
        return None
    j = int(np.flatnonzero(ok)[np.argmin(np.abs(along[ok] - c.regrasp_m))])
    try:
        g = plan_grasp(frame, mask, (float(us[j]), float(vs[j])), ctx.cfg.grasp,
                       avoid=(s_pos,), cable_radius_m=ctx.cable_radius_m, max_px=3.0)
    except NoGrasp:
        return None
    if not await grasp(ctx, puller, g, Grip.PINCH):
        return None
    # Never further back than the pulling arm's room (the held stretch then starts a little slack).
    held = float(np.dot(s_pos[:2] - g.point[:2], front[:2]))
    behind = min(held, max_behind - c.segment_m)
    await robot.move({puller: [Pose.top_down(_up(g.point, 0.1), g.yaw),
                               Pose.top_down(s_home - behind * front, yaw)],
                      slider: Pose.top_down(s_home, yaw)}, speed=2 * c.pull_speed_mps)
    await robot.wait(c.settle_s)
    return behind, max(held - behind, 0.0)


def _slide_direction(cable_dir: np.ndarray, max_angle: float) -> np.ndarray:
    """The slide direction: the cable's own, turned toward the robot's left-right axis by at most what the arms'
    reach needs (pulling toward or away from the body runs out of reach within centimetres)."""
    d = np.asarray(cable_dir, dtype=float) / max(float(np.linalg.norm(cable_dir)), 1e-9)
    axis = np.array([0.0, 1.0 if d[1] >= 0 else -1.0])
    ang = math.atan2(d[0] * axis[1] - d[1] * axis[0], float(d @ axis))  # signed angle from the y axis to d
    ang = float(np.clip(ang, -max_angle, max_angle))
    c, s_ = math.cos(ang), math.sin(ang)
    v = np.array([c * axis[0] - s_ * axis[1], s_ * axis[0] + c * axis[1]])
    return np.array([v[0], v[1], 0.0])


def _tracing_station(ctx: TrialContext, slider: Arm, puller: Arm, grasp_at: np.ndarray, front: np.ndarray,
                     yaw: float) -> tuple[np.ndarray, float]:
    """Where the sliding arm holds the cable up, and how far behind it the pulling arm can go: above the grasp,
    moved forward along the slide (toward the untraced cable, which stays ahead) as far as gives the pulling
    arm the most room."""
    c = ctx.cfg.tracing
    best: tuple[float, np.ndarray] | None = None
    for t in np.arange(0.0, c.station_advance_m + 1e-9, 0.1):
        p = grasp_at[:2] + t * front[:2]
        s_home = np.array([float(np.clip(p[0], *c.station_x_m)),
                           float(np.clip(p[1], -c.station_abs_y_m, c.station_abs_y_m)), c.height_m])
        if not ctx.robot.can_reach(slider, Pose.top_down(s_home, yaw)):
            continue
        low = np.array([0.0, 0.0, c.table_z_m - c.height_m])  # the pulling arm also lays the stretch down there
        room = next((float(b) for b in np.arange(c.max_behind_m, c.min_behind_m - 1e-9, -0.1)
                     if ctx.robot.can_reach(puller, Pose.top_down(s_home - b * front, yaw))
                     and ctx.robot.can_reach(puller, Pose.top_down(s_home - b * front + low, yaw))), 0.0)
        if best is None or room > best[0] + 1e-9:
            best = (room, s_home)
        if room >= c.max_behind_m - 1e-9:
            break
    if best is None or best[0] == 0.0:
        return np.array([0.35, 0.0, c.height_m]) + 0.2 * front, c.min_behind_m
    return best[1], best[0]


async def physical_trace(ctx: TrialContext, scene: Scene, params: TraceParams) -> PrimitiveOutcome:
    """Bimanual physical tracing from an endpoint (paper §IV-B, stop condition §IV-C).

    The pulling arm pinches behind the sliding arm (toward the endpoint); both lift the held stretch to the
    dangle height. Each segment the sliding arm cages, the pulling arm draws ``segment_m`` of cable through it
    and the sliding arm pinches again; then the cable settles, a frame is captured and the stop condition runs.
    When the pulling arm runs out of reach it re-grasps next to the sliding arm with the stretch laid on the
    table. (The paper walks the caged pulling arm back instead; in the simulator the cage's friction, 0.3–1 N,
    outweighs the ~0.1 N of traced cable hanging behind it, so that walk only makes slack sag between the arms.)
    """
    c = ctx.cfg.tracing
    robot = ctx.robot
    mpp = _metres_per_px(scene.frame)
    trace = params.trace
    if trace is None:
        trace, _ = await ctx.compute(lambda: ctx.perception.trace(scene.frame, params.endpoint_px))
    gap_px = int(c.grasp_gap_m / mpp)
    # The sliding grasp: visual tracing's grasp point, or one gap in from the endpoint if that is closer.
    slide_px = params.endpoint_px if params.from_endpoint else trace.grasp_px
    if _path_length_m(trace, slide_px, mpp) < c.grasp_gap_m + 0.03:
        slide_px = _px_along(trace, params.endpoint_px, gap_px + int(0.03 / mpp))
    traced_m = _path_length_m(trace, slide_px, mpp)
    pull_px = _px_along(trace, params.endpoint_px, int(max(traced_m - c.grasp_gap_m, c.pull_inset_m) / mpp))
    gs = plan(ctx, scene, slide_px)
    gp = plan(ctx, scene, pull_px, avoid=(gs.point,))
    traced_m = max(traced_m, float(np.linalg.norm(gs.point[:2] - gp.point[:2])))
    # Slide along the cable's own direction at the grasp, lifted straight up, so the untraced cable still lies
    # ahead on the table and is drawn straight through the cage (a station elsewhere made it double back
    # under the held stretch and jam at 15 N in the simulator).
    ahead = gs.point[:2] - gp.point[:2]
    k_slide = int(np.argmin(np.linalg.norm(trace.path - np.asarray(gs.px), axis=1))) if len(trace.path) else 0
    if len(trace.path) > k_slide + 20:
        # Visual tracing saw the cable beyond the grasp (it backs off from where it stopped): slide that way.
        u, v = (round(float(x)) for x in trace.path[min(k_slide + c.ahead_px, len(trace.path) - 1)])
        h, w = scene.frame.depth.shape
        if 0 <= v < h and 0 <= u < w and scene.frame.depth[v, u] > 0:
            beyond = scene.frame.points[v, u, :2].astype(np.float64) - gs.point[:2]
            if float(np.linalg.norm(beyond)) > 0.03:
                ahead = beyond
    front = _slide_direction(ahead, ctx.cfg.tracing.max_slide_angle_rad)
    yaw = jaw_yaw(front)
    # The sliding arm is the one on the side the cable is drawn toward, so the arms do not cross at the station,
    # unless that arm cannot reach its grasp.
    slider = Arm.LEFT if front[1] >= 0 else Arm.RIGHT
    if not (reachable(ctx, gs, slider) and reachable(ctx, gp, _other(slider))):
        slider = Arm.LEFT if gs.point[1] >= gp.point[1] else Arm.RIGHT
    puller = _other(slider)
    s_home, max_behind = _tracing_station(ctx, slider, puller, gs.point, front, yaw)
    for arm, g in ((puller, gp), (slider, gs)):
        if not await grasp(ctx, arm, g, Grip.PINCH):
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    # The straight distance between the grasps never exceeds the cable between them, so holding the jaws a
    # little closer than that never stretches the held stretch (pixel paths overestimate the arclength).
    behind = c.held_fraction * float(np.linalg.norm(gs.point[:2] - gp.point[:2]))
    await robot.move({puller: [Pose.top_down(_up(gp.point, 0.1), gp.yaw),
                               Pose.top_down(s_home - behind * front, yaw)],
                      slider: [Pose.top_down(_up(gs.point, 0.1), gs.yaw), Pose.top_down(s_home, yaw)]},
                     speed=2 * c.pull_speed_mps)
    await robot.wait(c.settle_s)
    detail: dict = {"slider": slider.value, "puller": puller.value, "segments": 0, "regrasps": 0, "jams": 0}
    jams = 0
    slack = 0.0  # held cable the next pulls take up before any is drawn through the cage
    for k in range(1, c.max_segments + 1):
        await ctx.check_time()
        if behind + c.segment_m > max_behind + 1e-9 or jams:
            again = await _regrasp_on_table(ctx, slider, puller, s_home, yaw, front, max_behind)
            if again is None:
                await release_all(ctx)
                return PrimitiveOutcome(Outcome.GRASP_MISSED, {**detail, "arm": puller.value,
                                                               "traced_m": round(traced_m, 3)})
            detail["regrasps"] += 1
            behind, slack = again
        await robot.set_grip(slider, Grip.CAGE)
        pull = await robot.move({puller: Pose.top_down(s_home - (behind + c.segment_m) * front, yaw)},
                                speed=c.pull_speed_mps, force_limit=c.force_limit_n)
        detail.setdefault("pull_peak_n", []).append(round(pull.peak_force_n.get(puller, 0.0), 2))
        now = float(np.dot(s_home[:2] - np.asarray(pull.final_poses[puller].position)[:2], front[:2]))
        moved = max(now - behind, 0.0)
        traced_m += max(moved - slack, 0.0)
        slack = max(slack - moved, 0.0)
        behind = now
        await robot.set_grip(slider, Grip.PINCH)
        await robot.wait(c.settle_s)
        detail["segments"] = k
        remaining = max(c.cable_length_m - traced_m, 0.0)
        frame, obs = await ctx.observe("stop_condition")
        slider_pos = np.asarray((await robot.state()).poses[slider].position)
        res, dt = await ctx.compute(lambda f=frame, p=slider_pos, r=remaining: ctx.perception.stop_condition(
            f, p, front, r))
        await ctx.emit(StopChecked(frame_id=obs.frame_id, segment=k, remaining_m=round(remaining, 3),
                                   result=res.to_dict(), compute_s=round(dt, 4),
                                   crop=_crop_geometry(frame, slider_pos, front, ctx.perception.cfg.stop)), None)
        if res.decision is StopDecision.ENDPOINT:
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.ENDPOINT_REACHED, {**detail, "traced_m": round(traced_m, 3)})
        if res.decision is StopDecision.KNOT:
            return PrimitiveOutcome(Outcome.KNOT_FOUND, {**detail, "traced_m": round(traced_m, 3), "by_force": False})
        # A torque stop the camera cannot explain: lay the stretch down and re-grasp (the cable re-hangs), and
        # treat it as a knot only if it jams again straight away.
        jams = jams + 1 if pull.stopped_by_force else 0
        detail["jams"] += int(pull.stopped_by_force)
        if jams >= c.jams_as_knot:
            return PrimitiveOutcome(Outcome.KNOT_FOUND, {**detail, "traced_m": round(traced_m, 3), "by_force": True})
    await release_all(ctx)
    return PrimitiveOutcome(Outcome.TRACE_LOST, {**detail, "traced_m": round(traced_m, 3)})


# --------------------------------------------------------------------------- knot isolation
@dataclass
class IsolateParams:
    slider: Arm
    puller: Arm

    def to_dict(self) -> dict:
        return {"slider": self.slider.value, "puller": self.puller.value}


async def isolate_knot(ctx: TrialContext, scene: Scene | None, params: IsolateParams) -> PrimitiveOutcome:
    """The sliding arm deposits the knot it holds on the table; the other arm sweeps the traced slack aside."""
    c = ctx.cfg.isolation
    robot = ctx.robot
    st = await robot.state()
    front = np.asarray(st.poses[params.slider].position) - np.asarray(st.poses[params.puller].position)
    front[2] = 0.0
    front /= max(float(np.linalg.norm(front)), 1e-9)
    deposit = np.array([*c.deposit_xy_m, c.deposit_z_m])
    yaw = jaw_yaw(front)
    await robot.move({params.slider: Pose.top_down(deposit, yaw),
                      params.puller: Pose.top_down(deposit - 0.15 * front, yaw)}, speed=c.speed_mps)
    await robot.set_grip(params.slider, Grip.OPEN)
    await robot.move({params.puller: Pose.top_down(deposit - (0.15 + c.sweep_m) * front, yaw)}, speed=c.speed_mps)
    await release_all(ctx)
    return PrimitiveOutcome(Outcome.OK, {"deposit": [round(v, 3) for v in deposit]})


# --------------------------------------------------------------------------- dual-cage separation
@dataclass
class DualCageParams:
    knot: KnotDetection

    def to_dict(self) -> dict:
        return {"knot": self.knot.to_dict()}


def _pull_targets(ctx: TrialContext, left: Grasp, right: Grasp, yaw_l: float, yaw_r: float
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    """End points of the pull: along the line through the two cages, as far apart as both arms can reach."""
    c = ctx.cfg.dual_cage
    d = left.point[:2] - right.point[:2]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    if d[1] < 0.5:  # keep the arms on their own sides of the body
        d = np.array([0.0, 1.0]) if d[1] < 0 else (d + np.array([0.0, 1.0])) / np.linalg.norm(d + np.array([0.0, 1.0]))
    centre = (left.point[:2] + right.point[:2]) / 2
    centre[0] = float(np.clip(centre[0], *c.reach_x_m))
    z = max(left.point[2], right.point[2]) + c.lift_m
    sep = c.separation_m
    while sep >= c.min_separation_m:
        pl = np.array([*(centre + sep / 2 * d), z])
        pr = np.array([*(centre - sep / 2 * d), z])
        from_l = Pose.top_down(_up(left.point, c.lift_m), yaw_l)
        from_r = Pose.top_down(_up(right.point, c.lift_m), yaw_r)
        if ctx.robot.can_reach(Arm.LEFT, Pose.top_down(pl, yaw_l), path_from=from_l) and \
                ctx.robot.can_reach(Arm.RIGHT, Pose.top_down(pr, yaw_r), path_from=from_r):
            return pl, pr, sep
        sep -= 0.05
    return pl, pr, sep


def _wiggle(start: np.ndarray, end: np.ndarray, yaw: float, n: int, amp: float) -> list[Pose]:
    """Waypoints from start to end with the wrist turned ±amp, n times (15 x 0.2 rad in the paper)."""
    out = []
    for k in range(1, 2 * n + 1):
        u = k / (2 * n)
        out.append(Pose.top_down(start + u * (end - start), yaw + (amp if k % 2 else -amp) * (k < 2 * n)))
    return out


async def dual_cage_separate(ctx: TrialContext, scene: Scene, params: DualCageParams) -> PrimitiveOutcome:
    """Cage two points inside the knot and pull apart as far as reach allows while wiggling the wrists; stop and
    reset when the load passes the force limit (paper §IV-B)."""
    c = ctx.cfg.dual_cage
    p0, p1 = params.knot.pull_points
    g0 = plan(ctx, scene, p0)
    g1 = plan(ctx, scene, p1, avoid=(g0.point,))
    left, right = (g0, g1) if g0.point[1] >= g1.point[1] else (g1, g0)
    for arm, g in ((Arm.LEFT, left), (Arm.RIGHT, right)):
        if not await grasp(ctx, arm, g, Grip.CAGE):
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    pl, pr, sep = _pull_targets(ctx, left, right, left.yaw, right.yaw)
    lift = {Arm.LEFT: Pose.top_down(_up(left.point, c.lift_m), left.yaw),
            Arm.RIGHT: Pose.top_down(_up(right.point, c.lift_m), right.yaw)}
    await ctx.robot.move(lift, speed=c.speed_mps)
    res = await ctx.robot.move(
        {Arm.LEFT: _wiggle(_up(left.point, c.lift_m), pl, left.yaw, c.wiggles, c.wiggle_rad),
         Arm.RIGHT: _wiggle(_up(right.point, c.lift_m), pr, right.yaw, c.wiggles, c.wiggle_rad)},
        speed=c.speed_mps, force_limit=c.force_limit_n)
    await release_all(ctx)
    detail = {"grasps": [left.to_dict(), right.to_dict()], "separation_m": round(sep, 3),
              "peak_force_n": {a.value: round(f, 2) for a, f in res.peak_force_n.items()}}
    if res.stopped_by_force:
        return PrimitiveOutcome(Outcome.FORCE_STOP, detail)
    return PrimitiveOutcome(Outcome.OK, detail)


PRIMITIVES = {
    "reidemeister": reidemeister,
    "shake": shake,
    "physical_trace": physical_trace,
    "isolate_knot": isolate_knot,
    "dual_cage_separate": dual_cage_separate,
}

__all__ = ["FAILED", "PRIMITIVES", "DualCageParams", "IsolateParams", "NoGrasp", "Outcome", "PrimitiveOutcome",
           "ReidemeisterParams", "Scene", "ShakeParams", "TraceParams", "grasp", "release_all"]


def _crop_geometry(frame: Frame, gripper: np.ndarray, front: np.ndarray,
                   cfg: stop_condition.StopConditionConfig) -> dict[str, list[list[float]]]:
    """The stop condition's crop as logged: corners in the base frame and in the image."""
    corners = stop_condition.crop_corners(gripper, front, cfg)
    uv, _ = frame.camera.project(corners)
    return {"corners_m": np.round(corners, 4).tolist(), "corners_px": np.round(uv, 1).tolist()}
