"""Bimanual physical tracing (paper §IV-B, stop condition §IV-C): from an endpoint, the sliding arm cages and the
pulling arm draws the cable through it 0.1 m at a time, with the cable dangling 0.45 m above the table so loose
loops fall away, until the stop condition sees the far endpoint (the cable is verified untangled) or a knot."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Any, ClassVar

import numpy as np

from server.core import Arm, Grip, Pose
from server.sgtm.context import TrialContext
from server.sgtm.events import StopChecked
from server.sgtm.grasp_planner import (
    Grasp,
    NoGrasp,
    grasp_candidates,
    jaw_yaw,
    plan_grasp,
    strand_arclength,
    strand_pixels,
)
from server.sgtm.primitives.grasping import (
    above,
    grasp,
    grasp_poses,
    metres_per_px,
    other_arm,
    path_ok,
    plan,
    px_along,
    reaches,
    release_all,
)
from server.sgtm.primitives.types import Outcome, Primitive, PrimitiveOutcome, PrimitiveParams, Scene
from server.vision import stop_condition
from server.vision.frame import Frame
from server.vision.percept import StopDecision, StopResult, TraceResult


@dataclass
class TraceParams(PrimitiveParams):
    primitive: ClassVar[Primitive] = Primitive.PHYSICAL_TRACE
    endpoint_px: tuple[float, float]
    trace: TraceResult | None
    from_endpoint: bool = False  # start at the endpoint, not at visual tracing's grasp point

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"endpoint_px": [round(v, 1) for v in self.endpoint_px]}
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


def slide_direction(cable_dir: np.ndarray, max_angle: float) -> np.ndarray:
    """The slide direction: the cable's own, turned toward the robot's left-right axis by at most what the arms'
    reach needs (pulling toward or away from the body runs out of reach within centimetres)."""
    d = np.asarray(cable_dir, dtype=float) / max(float(np.linalg.norm(cable_dir)), 1e-9)
    axis = np.array([0.0, 1.0 if d[1] >= 0 else -1.0])
    ang = math.atan2(d[0] * axis[1] - d[1] * axis[0], float(d @ axis))  # signed angle from the y axis to d
    ang = float(np.clip(ang, -max_angle, max_angle))
    c, s_ = math.cos(ang), math.sin(ang)
    v = np.array([c * axis[0] - s_ * axis[1], s_ * axis[0] + c * axis[1]])
    return np.array([v[0], v[1], 0.0])


def _tracing_station(
    ctx: TrialContext, slider: Arm, puller: Arm, grasp_at: np.ndarray, front: np.ndarray, yaw: float
) -> tuple[np.ndarray, float]:
    """Where the sliding arm holds the cable up, and how far behind it the pulling arm can go: above the grasp,
    moved forward along the slide (toward the untraced cable, which stays ahead) as far as gives the pulling
    arm the most room."""
    c = ctx.cfg.tracing
    best: tuple[float, np.ndarray] | None = None
    for t in np.arange(0.0, c.station_advance_m + 1e-9, c.station_step_m):
        p = grasp_at[:2] + t * front[:2]
        s_home = np.array(
            [
                float(np.clip(p[0], *c.station_x_m)),
                float(np.clip(p[1], -c.station_abs_y_m, c.station_abs_y_m)),
                c.height_m,
            ]
        )
        if not ctx.robot.can_reach(slider, Pose.top_down(s_home, yaw)):
            continue
        low = np.array([0.0, 0.0, c.table_z_m - c.height_m])  # the pulling arm also lays the stretch down there
        room = next(
            (
                float(b)
                for b in np.arange(c.max_behind_m, c.min_behind_m - 1e-9, -c.station_step_m)
                if ctx.robot.can_reach(puller, Pose.top_down(s_home - b * front, yaw))
                and ctx.robot.can_reach(puller, Pose.top_down(s_home - b * front + low, yaw))
            ),
            0.0,
        )
        if best is None or room > best[0] + 1e-9:
            best = (room, s_home)
        if room >= c.max_behind_m - 1e-9:
            break
    if best is None or best[0] == 0.0:
        xy = np.array(c.fallback_station_xy_m)
        return np.array([*xy, c.height_m]) + c.fallback_station_advance_m * front, c.min_behind_m
    return best[1], best[0]


def _forward_room(ctx: TrialContext, slider: Arm, s_home: np.ndarray, front: np.ndarray, yaw: float) -> float:
    """How far the sliding arm can slide forward from its station (and still lay the cable down there for a
    re-grasp), in segment steps up to ``slide_forward_m``."""
    c = ctx.cfg.tracing
    low = np.array([0.0, 0.0, c.table_z_m - c.height_m])
    room = 0.0
    for a in np.arange(c.segment_m, c.slide_forward_m + 1e-9, c.segment_m):
        p = s_home + a * front
        if not (
            ctx.robot.can_reach(slider, Pose.top_down(p, yaw))
            and ctx.robot.can_reach(slider, Pose.top_down(p + low, yaw))
        ):
            break
        room = float(a)
    return room


@dataclass
class TracePlan:
    slider: Arm
    puller: Arm
    gs: Grasp
    gp: Grasp
    front: np.ndarray
    yaw: float
    s_home: np.ndarray
    max_behind: float  # how far behind the sliding arm the pulling arm can go
    ahead: float  # how far forward along the slide the sliding arm can go from its station
    behind: float
    traced_m: float


def _reachable_as(ctx: TrialContext, arm: Arm, g: Grasp, start: Pose | None = None) -> Grasp | None:
    """The grasp, or the same grasp with the wrist turned round, if the arm can make it (and, given its pose now,
    go straight from there to above it)."""
    for v in (g, g.turned()):
        if reaches(ctx, arm, v) and (
            start is None or ctx.robot.can_reach(arm, grasp_poses(ctx, v)[0], path_from=start)
        ):
            return v
    return None


def plan_trace(ctx: TrialContext, scene: Scene, params: TraceParams) -> TracePlan:
    """The sliding and pulling grasps, the slide direction and the station the arms lift the cable to; raises
    ``NoGrasp`` when the arms cannot take the cable up there."""
    trace = params.trace
    if trace is None:
        try:
            trace = ctx.perception.trace(scene.frame, params.endpoint_px)
        except ValueError as e:  # no cable at the endpoint
            raise NoGrasp(str(e)) from e
    c = ctx.cfg.tracing
    gc = ctx.cfg.grasp
    mpp = metres_per_px(scene.frame)
    gap_px = int(c.grasp_gap_m / mpp)
    # The sliding grasp: visual tracing's grasp point, or one gap in from the endpoint if that is closer.
    slide_px = params.endpoint_px if params.from_endpoint else trace.grasp_px
    if _path_length_m(trace, slide_px, mpp) < c.grasp_gap_m + c.slide_margin_m:
        slide_px = px_along(trace, params.endpoint_px, gap_px + int(c.slide_margin_m / mpp), gc.trace_margin_px)
    traced_m = _path_length_m(trace, slide_px, mpp)
    pull_px = px_along(
        trace, params.endpoint_px, int(max(traced_m - c.grasp_gap_m, c.pull_inset_m) / mpp), gc.trace_margin_px
    )
    _, gs = plan(ctx, scene, slide_px)
    # Slide along the cable's own direction at the grasp, lifted straight up, so the untraced cable still lies
    # ahead on the table and is drawn straight through the cage (a station elsewhere made it double back
    # under the held stretch and jam at 15 N in the simulator).
    gp_cands = grasp_candidates(
        scene.frame,
        scene.mask,
        pull_px,
        gc,
        avoid=(gs.point,),
        cable_radius_m=ctx.cable_radius_m,
        keep_off_px=scene.endpoints_px,
    )
    ahead = gs.point[:2] - gp_cands[0].point[:2]
    k_slide = int(np.argmin(np.linalg.norm(trace.path - np.asarray(gs.px), axis=1))) if len(trace.path) else 0
    if len(trace.path) > k_slide + c.ahead_min_px:
        # Visual tracing saw the cable beyond the grasp (it backs off from where it stopped): slide that way.
        u, v = (round(float(x)) for x in trace.path[min(k_slide + c.ahead_px, len(trace.path) - 1)])
        h, w = scene.frame.depth.shape
        if 0 <= v < h and 0 <= u < w and scene.frame.depth[v, u] > 0:
            beyond = scene.frame.points[v, u, :2].astype(np.float64) - gs.point[:2]
            if float(np.linalg.norm(beyond)) > c.ahead_min_m:
                ahead = beyond
    front = slide_direction(ahead, c.max_slide_angle_rad)
    yaw = jaw_yaw(front)
    # The sliding arm is the one on the side the cable is drawn toward, so the arms do not cross at the station,
    # unless that arm cannot reach its grasp.
    first = Arm.LEFT if front[1] >= 0 else Arm.RIGHT
    for slider in (first, other_arm(first)):
        puller = other_arm(slider)
        gs_ok = _reachable_as(ctx, slider, gs)
        if gs_ok is None:
            continue
        gp_ok = next(
            (r for g in gp_cands[: gc.max_reach_checks] if (r := _reachable_as(ctx, puller, g)) is not None), None
        )
        if gp_ok is None:
            continue
        s_home, max_behind = _tracing_station(ctx, slider, puller, gs_ok.point, front, yaw)
        traced = max(traced_m, float(np.linalg.norm(gs_ok.point[:2] - gp_ok.point[:2])))
        # The straight distance between the grasps never exceeds the cable between them, so holding the jaws a
        # little closer than that never stretches the held stretch (pixel paths overestimate the arclength).
        behind = c.held_fraction * float(np.linalg.norm(gs_ok.point[:2] - gp_ok.point[:2]))
        lifts = {
            slider: [Pose.top_down(above(gs_ok.point, c.clear_m), gs_ok.yaw), Pose.top_down(s_home, yaw)],
            puller: [
                Pose.top_down(above(gp_ok.point, c.clear_m), gp_ok.yaw),
                Pose.top_down(s_home - behind * front, yaw),
            ],
        }
        if all(path_ok(ctx, a, Pose.top_down(g.point, g.yaw), lifts[a]) for a, g in ((slider, gs_ok), (puller, gp_ok))):
            ahead = _forward_room(ctx, slider, s_home, front, yaw)
            return TracePlan(slider, puller, gs_ok, gp_ok, front, yaw, s_home, max_behind, ahead, behind, traced)
    raise NoGrasp("the arms cannot take up the cable for tracing there", unreachable=True)


def _lay_down_spot(ctx: TrialContext, puller: Arm, start: Pose, front: np.ndarray) -> tuple[Pose, Pose] | None:
    """Where the pulling arm lays the held stretch down (swung sideways, toward the middle of the workspace first,
    else moved forward) and the pose it lifts to once released; both paths checked, since low and far out to the
    side that lift can pass a singularity. None if no spot is reachable."""
    c = ctx.cfg.tracing
    side = np.array([-front[1], front[0], 0.0])
    p_now = np.asarray(start.position)
    middle_x = float(np.mean(c.station_x_m))
    if abs(p_now[0] + side[0] * c.regrasp_swing_m - middle_x) > abs(p_now[0] - side[0] * c.regrasp_swing_m - middle_x):
        side = -side
    for forward in c.regrasp_forward_m:
        for swing in (c.regrasp_swing_m, -c.regrasp_swing_m, 0.0):
            xy = p_now[:2] + swing * side[:2] + forward * front[:2]
            low = start.with_position(np.array([*xy, c.table_z_m]))
            up = low.with_position(above(low.position, ctx.cfg.grasp.approach_m))
            if path_ok(ctx, puller, start, (low, up)):
                return low, up
    return None


async def _regrasp_on_table(
    ctx: TrialContext,
    slider: Arm,
    puller: Arm,
    s_home: np.ndarray,
    yaw: float,
    front: np.ndarray,
    max_behind: float,
    held_m: float,
) -> tuple[float, float] | str:
    """Bring the pulling arm back toward the sliding arm: lay the held stretch (``held_m`` of cable) on the
    table, re-grasp it ``regrasp_m`` of cable behind the sliding arm (planned on a fresh frame, along the laid
    stretch), and lift back to the dangle height. Returns the pulling arm's new distance behind the sliding arm
    and the slack that leaves in the held stretch, or why no re-grasp could be made (logged with the trace)."""
    c = ctx.cfg.tracing
    robot = ctx.robot
    st = await robot.state()
    # Lay the sliding arm's end down first, then the held stretch swung sideways: the untraced cable that hangs
    # from the sliding arm (often leaning back under the held stretch) then lies apart from the stretch.
    s_low = st.poses[slider].with_position(np.array([*st.poses[slider].position[:2], c.table_z_m]))
    lay = _lay_down_spot(ctx, puller, st.poses[puller], front)
    if lay is None or not robot.can_reach(slider, s_low, path_from=st.poses[slider]):
        return "no_lay_down_spot"
    p_low, up = lay
    await robot.move({slider: s_low}, speed=c.transfer_speed_mps)
    await robot.move({puller: p_low}, speed=c.transfer_speed_mps)
    await robot.set_grip(puller, Grip.OPEN)
    await robot.move({puller: up}, speed=ctx.cfg.free_speed_mps)
    await robot.wait(c.regrasp_settle_s)
    frame, _ = await ctx.observe("regrasp")
    s_pos = np.asarray(s_low.position)
    p_pos = np.asarray(p_low.position)
    target, _ = await ctx.compute(
        lambda: _regrasp_target(ctx, frame, puller, s_pos, p_pos, held_m, start=up), kind="planning"
    )
    if target is None:
        return "no_regrasp_target"
    g, held = target
    if not await grasp(ctx, puller, g, Grip.PINCH):
        return "regrasp_closed_on_nothing"
    # Never further back than the pulling arm's room (the held stretch then starts a little slack).
    behind = min(held, max_behind - c.segment_m)
    await robot.move(
        {
            puller: [Pose.top_down(above(g.point, c.clear_m), g.yaw), Pose.top_down(s_home - behind * front, yaw)],
            slider: Pose.top_down(s_home, yaw),
        },
        speed=c.transfer_speed_mps,
    )
    await robot.wait(c.settle_s)
    return behind, max(held - behind, 0.0)


def _laid_stretch(
    ctx: TrialContext,
    frame: Frame,
    valid: np.ndarray,
    p_pos: np.ndarray,
    s_pos: np.ndarray,
    held_m: float,
    radius_px: int,
) -> tuple[tuple[int, int], np.ndarray]:
    """The seed pixel and the strand (pixels v, u) of the stretch laid down from the pulling arm's jaws: the
    gripper above them hides the cable under them, so the strands seen around them are the stretch, the traced
    cable behind it and any other cable lying there. The stretch is the strand that reaches the sliding arm's jaws
    with about the held cable's length (the untraced cable reaches them too, with more); failing that, the one
    that runs nearest them. Cable rising toward the released jaws and specks shorter than
    ``regrasp_min_strand_m`` seed nothing (each once used up a try)."""
    c = ctx.cfg.tracing
    mpp = metres_per_px(frame)
    vs, us = np.nonzero(valid)
    (pu, pv), _ = frame.camera.project(p_pos)
    d = np.hypot(us - pu, vs - pv)
    near = np.flatnonzero(d < max(c.regrasp_seed_m / mpp, float(d.min()) + 1.0))
    near = near[frame.points[vs[near], us[near], 2] < c.regrasp_on_table_radii * ctx.cable_radius_m]
    min_px = c.regrasp_min_strand_m * 2 * ctx.cable_radius_m / mpp**2  # pixels a strand that long covers
    taken = np.zeros(valid.shape, bool)
    by_length: tuple[float, tuple[int, int], np.ndarray] | None = None
    by_reach: tuple[float, tuple[int, int], np.ndarray] | None = None
    tries = 0
    for k in near[np.argsort(d[near])]:
        if taken[vs[k], us[k]]:
            continue
        seed = (int(us[k]), int(vs[k]))
        strand = strand_pixels(frame, valid, seed, radius_px, ctx.cfg.grasp.strand_step_m)
        taken[strand[:, 0], strand[:, 1]] = True
        taken[vs[k], us[k]] = True
        if len(strand) < min_px:
            continue
        to_jaws = np.linalg.norm(frame.points[strand[:, 0], strand[:, 1], :2] - s_pos[:2], axis=1)
        reach = float(to_jaws.min())
        if by_reach is None or reach < by_reach[0]:
            by_reach = (reach, seed, strand)
        at_jaws = np.flatnonzero(to_jaws < c.regrasp_jaws_m)
        if len(at_jaws):
            along = strand_arclength(frame, strand, seed)[at_jaws] + to_jaws[at_jaws]
            miss = abs(float(along.min()) - held_m)
            if by_length is None or miss < by_length[0]:
                by_length = (miss, seed, strand)
        tries += 1
        if tries >= c.regrasp_seed_tries:
            break
    best = by_length or by_reach
    if best is None:
        return (int(us[0]), int(vs[0])), np.zeros((0, 2), dtype=np.int64)
    return best[1], best[2]


def _regrasp_target(
    ctx: TrialContext,
    frame: Frame,
    puller: Arm,
    s_pos: np.ndarray,
    p_pos: np.ndarray,
    held_m: float,
    start: Pose | None = None,
) -> tuple[Grasp, float] | None:
    """The re-grasp on the stretch just laid down, and the cable it leaves between it and the sliding arm's jaws.

    The stretch is the cable connected (by depth continuity) to the cable under the pulling arm's jaws, lying on
    the table (not on another strand). Where it runs straight from jaws to jaws, take cable in that corridor
    nearest ``regrasp_m`` from the sliding arm. A laid stretch often bows sideways instead: then follow it along
    its own curve from the pulling arm's jaws and take the point that leaves ``regrasp_m`` of cable to the sliding
    arm's, within ``regrasp_bowed_window_m`` of that. Either way at least ``regrasp_min_along_m`` from the sliding
    jaws, ``regrasp_end_clear_m`` from the pulling arm's, within the pulling arm's room less a segment, and that
    the pulling arm reaches from ``start``."""
    c = ctx.cfg.tracing
    gc = ctx.cfg.grasp
    mask = ctx.perception.mask(frame)
    valid = mask & (frame.depth > 0)
    if not valid.any():
        return None
    span = float(np.linalg.norm(p_pos[:2] - s_pos[:2]))
    seed, strand = _laid_stretch(
        ctx,
        frame,
        valid,
        p_pos,
        s_pos,
        held_m,
        int(max(span, held_m) / metres_per_px(frame)) + c.regrasp_strand_pad_px,
    )
    pts = frame.points[strand[:, 0], strand[:, 1]].astype(np.float64)
    d_slider = np.linalg.norm(pts[:, :2] - s_pos[:2], axis=1)
    between = (
        (d_slider > c.regrasp_min_along_m)
        & (d_slider < span - c.regrasp_end_clear_m)
        & (pts[:, 2] < c.regrasp_on_table_radii * ctx.cable_radius_m)
    )
    # Straight: on the line between the jaws.
    axis = (p_pos[:2] - s_pos[:2]) / max(span, 1e-9)
    rel = pts[:, :2] - s_pos[:2]
    along = rel @ axis
    off = np.abs(rel[:, 0] * axis[1] - rel[:, 1] * axis[0])
    # A re-grasp further back than the pulling arm's room less a segment gains nothing: that is not the stretch.
    gains = d_slider <= c.max_behind_m - c.segment_m
    straight = np.flatnonzero(between & gains & (off < c.regrasp_corridor_m) & (along > c.regrasp_min_along_m))
    straight = straight[np.argsort(np.abs(along[straight] - c.regrasp_m))]
    # Bowed: along the stretch, measured the same way to where it reaches the sliding jaws (the first cable there
    # from the pulling arm's side; the untraced cable beyond them is further along), else what the pulls held.
    from_puller = strand_arclength(frame, strand, seed)
    at_jaws = np.flatnonzero((d_slider < c.regrasp_jaws_m) & np.isfinite(from_puller))
    if len(at_jaws):
        end = at_jaws[np.argmin(from_puller[at_jaws])]
        length = float(from_puller[end] + d_slider[end])
    else:
        length = max(held_m, span)
    to_slider = length - from_puller
    bowed = np.flatnonzero(
        between & (from_puller > c.regrasp_end_clear_m) & (np.abs(to_slider - c.regrasp_m) < c.regrasp_bowed_window_m)
    )
    bowed = bowed[np.argsort(np.abs(to_slider[bowed] - c.regrasp_m))]
    for order, left in ((straight, d_slider), (bowed, to_slider)):
        tried = 0
        for j in order:
            try:
                g = plan_grasp(
                    frame,
                    mask,
                    (float(strand[j, 1]), float(strand[j, 0])),
                    gc,
                    avoid=(s_pos,),
                    cable_radius_m=ctx.cable_radius_m,
                    max_px=c.regrasp_max_px,
                )
            except NoGrasp:
                continue
            if (v := _reachable_as(ctx, puller, g, start)) is not None:
                at = int(np.argmin(np.hypot(strand[:, 1] - g.px[0], strand[:, 0] - g.px[1])))
                return v, float(left[at])
            tried += 1
            if tried >= gc.max_reach_checks:
                break
    return None


def _plug_at_cage(ctx: TrialContext, res: StopResult, remaining_m: float) -> bool:
    """A pull stopped by the torque limit with nothing ahead of the sliding gripper, in the last stretch where the
    stop condition looks for the endpoint: the plug has reached the cage (it cannot pass), hidden under the
    gripper from the overhead camera. A knot jammed there would fill the crop ahead (ours; the paper's tracing
    has no force stop)."""
    return remaining_m <= ctx.perception.cfg.stop.endpoint_ignore_over_m and res.n_points < res.knot_points_needed


def _crop_geometry(
    frame: Frame, gripper: np.ndarray, front: np.ndarray, cfg: stop_condition.StopConditionConfig
) -> dict[str, list[list[float]]]:
    """The stop condition's crop as logged: corners in the base frame and in the image."""
    corners = stop_condition.crop_corners(gripper, front, cfg)
    uv, _ = frame.camera.project(corners)
    return {"corners_m": np.round(corners, 4).tolist(), "corners_px": np.round(uv, 1).tolist()}


async def execute_trace(ctx: TrialContext, tp: TracePlan) -> PrimitiveOutcome:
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
    slider, puller, front, yaw, s_home = tp.slider, tp.puller, tp.front, tp.yaw, tp.s_home
    traced_m, behind, max_behind = tp.traced_m, tp.behind, tp.max_behind
    for arm, g in ((puller, tp.gp), (slider, tp.gs)):
        if not await grasp(ctx, arm, g, Grip.PINCH):
            await release_all(ctx)
            return PrimitiveOutcome(Outcome.GRASP_MISSED, {"arm": arm.value})
    await robot.move(
        {
            puller: [
                Pose.top_down(above(tp.gp.point, c.clear_m), tp.gp.yaw),
                Pose.top_down(s_home - behind * front, yaw),
            ],
            slider: [Pose.top_down(above(tp.gs.point, c.clear_m), tp.gs.yaw), Pose.top_down(s_home, yaw)],
        },
        speed=c.transfer_speed_mps,
    )
    await robot.wait(c.settle_s)
    detail: dict[str, Any] = {
        "slider": slider.value,
        "puller": puller.value,
        "segments": 0,
        "regrasps": 0,
        "jams": 0,
        "room_m": round(max_behind, 2),
        "forward_room_m": round(tp.ahead, 2),
    }
    jams = 0
    slack = 0.0  # held cable the next pulls take up before any is drawn through the cage
    advanced = 0.0  # how far the sliding arm has moved forward from its station along the slide
    eps = 1e-9
    for k in range(1, c.max_segments + 1):
        await ctx.check_time()
        puller_room = behind + c.segment_m <= max_behind + eps
        if jams or not (puller_room or advanced + c.segment_m <= tp.ahead + eps):
            again = await _regrasp_on_table(
                ctx, slider, puller, s_home, yaw, front, max_behind, behind + advanced + slack
            )
            if isinstance(again, str):
                await release_all(ctx)
                return PrimitiveOutcome(
                    Outcome.GRASP_MISSED,
                    {**detail, "arm": puller.value, "regrasp": again, "traced_m": round(traced_m, 3)},
                )
            detail["regrasps"] += 1
            behind, slack = again
            advanced = 0.0
            puller_room = True
        await robot.set_grip(slider, Grip.CAGE)
        if puller_room:
            # The pulling arm draws the cable back through the sliding arm's cage.
            pull = await robot.move(
                {puller: Pose.top_down(s_home - (behind + c.segment_m) * front, yaw)},
                speed=c.pull_speed_mps,
                force_limit=c.force_limit_n,
            )
            now = float(np.dot(s_home[:2] - np.asarray(pull.final_poses[puller].position)[:2], front[:2]))
            moved = max(now - behind, 0.0)
            behind = now
            mover = puller
        else:
            # The pulling arm is out of room: the caged sliding arm slides forward along the cable instead.
            pull = await robot.move(
                {slider: Pose.top_down(s_home + (advanced + c.segment_m) * front, yaw)},
                speed=c.pull_speed_mps,
                force_limit=c.force_limit_n,
            )
            now = float(np.dot(np.asarray(pull.final_poses[slider].position)[:2] - s_home[:2], front[:2]))
            moved = max(now - advanced, 0.0)
            advanced = now
            mover = slider
        detail.setdefault("pull_peak_n", []).append(round(pull.peak_force_n.get(mover, 0.0), 2))
        traced_m += max(moved - slack, 0.0)
        slack = max(slack - moved, 0.0)
        await robot.set_grip(slider, Grip.PINCH)
        await robot.wait(c.settle_s)
        detail["segments"] = k
        remaining = max(c.cable_length_m - traced_m, 0.0)
        frame, obs = await ctx.observe("stop_condition")
        slider_pos = np.asarray((await robot.state()).poses[slider].position)
        res, dt = await ctx.compute(partial(ctx.perception.stop_condition, frame, slider_pos, front, remaining))
        await ctx.emit(
            StopChecked(
                frame_id=obs.frame_id,
                segment=k,
                remaining_m=round(remaining, 3),
                result=res.to_dict(),
                compute_s=round(dt, 4),
                crop=_crop_geometry(frame, slider_pos, front, ctx.perception.cfg.stop),
            ),
            None,
        )
        if res.decision is StopDecision.STRAIGHT and pull.stopped_by_force and _plug_at_cage(ctx, res, remaining):
            await release_all(ctx)
            return PrimitiveOutcome(
                Outcome.ENDPOINT_REACHED, {**detail, "traced_m": round(traced_m, 3), "plug_at_cage": True}
            )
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
