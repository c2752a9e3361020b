"""Coming down on the cable and letting it go, and the grasp planning every primitive shares: the analytic
planner's candidates, kept only where an arm can make the grasp (the planner's IK check, paper §IV-B)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from server.core import Arm, Grip, Pose
from server.sgtm.config import GraspConfig
from server.sgtm.context import TrialContext
from server.sgtm.grasp_planner import Grasp, NoGrasp, grasp_candidates
from server.sgtm.primitives.types import Scene
from server.vision.frame import Frame
from server.vision.percept import TraceResult


def above(point: np.ndarray | Sequence[float], dz: float) -> np.ndarray:
    """A point ``dz`` above another."""
    lifted: np.ndarray = np.asarray(point, dtype=np.float64) + np.array([0.0, 0.0, dz])
    return lifted


def other_arm(arm: Arm) -> Arm:
    return Arm.RIGHT if arm is Arm.LEFT else Arm.LEFT


def metres_per_px(frame: Frame) -> float:
    """Image scale at the table (the camera looks straight down)."""
    cam = frame.camera
    return float(cam.T_base_camera[2, 3]) / cam.fx


def px_along(trace: TraceResult | None, start: tuple[float, float], n_px: int, margin_px: int) -> tuple[float, float]:
    """The pixel ``n_px`` along a visual trace from its endpoint, ``margin_px`` short of where it stopped (the
    endpoint itself without a trace)."""
    if trace is None or len(trace.path) == 0:
        return start
    k = max(0, min(n_px, len(trace.path) - margin_px))
    return (float(trace.path[k][0]), float(trace.path[k][1]))


def path_ok(ctx: TrialContext, arm: Arm, start: Pose, waypoints: Sequence[Pose]) -> bool:
    """Whether the arm can go from ``start`` through every waypoint along straight paths (kinematics only)."""
    prev = start
    for p in waypoints:
        if not ctx.robot.can_reach(arm, p, path_from=prev):
            return False
        prev = p
    return True


def grasp_poses(ctx: TrialContext, g: Grasp) -> tuple[Pose, Pose]:
    """The approach pose above a grasp and the grasp pose itself."""
    return (Pose.top_down(above(g.point, ctx.cfg.grasp.approach_m), g.yaw), Pose.top_down(g.point, g.yaw))


def reaches(ctx: TrialContext, arm: Arm, g: Grasp) -> bool:
    """The planner's IK check: the arm reaches the approach pose and comes straight down onto the grasp."""
    hover, at = grasp_poses(ctx, g)
    return ctx.robot.can_reach(arm, hover) and ctx.robot.can_reach(arm, at, path_from=hover)


def plan(
    ctx: TrialContext,
    scene: Scene,
    px: tuple[float, float],
    arms: Sequence[Arm] = (Arm.LEFT, Arm.RIGHT),
    avoid: Sequence[np.ndarray] = (),
    wide: bool = False,
) -> tuple[Arm, Grasp]:
    """The best grasp near ``px`` that one of ``arms`` (tried in order) can make, with the wrist turned either
    way; ``wide`` widens the search when any cable point will do. Raises ``NoGrasp`` (``unreachable`` when
    grasps exist but no arm reaches them)."""
    gc = ctx.cfg.grasp

    def candidates(cfg: GraspConfig, max_px: float | None = None) -> list[Grasp]:
        return grasp_candidates(
            scene.frame,
            scene.mask,
            px,
            cfg,
            avoid=avoid,
            cable_radius_m=ctx.cable_radius_m,
            max_px=max_px,
            keep_off_px=scene.endpoints_px,
        )

    try:
        cands = candidates(gc)
    except NoGrasp:
        if not wide:
            raise
        cands = candidates(gc.wide(), max_px=gc.wide_max_px)
    for g in cands[: gc.max_reach_checks]:
        for arm in arms:
            for variant in (g, g.turned()):
                if reaches(ctx, arm, variant):
                    return arm, variant
    g = cands[0]
    names = " or ".join(a.value for a in arms)
    raise NoGrasp(
        f"no grasp near ({g.point[0]:.3f}, {g.point[1]:.3f}) m that the {names} arm can reach", unreachable=True
    )


async def grasp(ctx: TrialContext, arm: Arm, g: Grasp, grip: Grip) -> bool:
    """Come down on a planned grasp and close the jaws; True if cable is between them."""
    hover, at = grasp_poses(ctx, g)
    await ctx.robot.set_grip(arm, Grip.OPEN)
    await ctx.robot.move({arm: hover}, speed=ctx.cfg.free_speed_mps)
    await ctx.robot.move({arm: at}, speed=ctx.cfg.grasp.approach_speed_mps)
    await ctx.robot.set_grip(arm, grip)
    return (await ctx.robot.state()).holding[arm]


async def release_all(ctx: TrialContext) -> None:
    """Open both jaws, back off upward, let the cable settle, go home (out of its way and mostly out of view)."""
    robot = ctx.robot
    c = ctx.cfg.release
    for arm in Arm:
        await robot.set_grip(arm, Grip.OPEN)
    st = await robot.state()
    # Back off straight up where the arm can (an arm reaching across the body near its limit goes home at once).
    up = {a: p.with_position(above(p.position, c.lift_m)) for a, p in st.poses.items()}
    up = {a: p for a, p in up.items() if robot.can_reach(a, p, path_from=st.poses[a])}
    if up:
        await robot.move(up, speed=ctx.cfg.free_speed_mps)
    await robot.wait(c.settle_s)
    await robot.home()
