"""Every SGTM parameter, named once, with the paper's value as its default (the original code's where the paper
is silent, marked "code"; ours where neither says, marked "ours"). design/paper-and-anchors.md §4–§7."""

from __future__ import annotations

from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class GraspConfig:
    """The analytic grasp planner (paper §IV-B; the code's flood-fill radius and clearances)."""

    neighbourhood_m: float = 0.015  # code: flood-fill radius for the local cable axis
    clearance_m: float = 0.012  # ours: no other strand within this of the jaws (the ring is 2 cm across)
    search_m: float = 0.04  # ours: how far along the cable to look for a clearer grasp than the one asked for
    wide_search_m: float = 0.12  # ours: for shakes, where any nearby cable point will do
    min_gripper_gap_m: float = 0.06  # ours: the two grippers' jaws must stay this far apart
    approach_m: float = 0.05  # ours: come down from this far above the grasp
    approach_speed_mps: float = 0.1
    grasp_depth_m: float = 0.0  # code: 3 mm into the cable; our jaws close around the centreline
    # code: the flood fill continues while neighbouring depths differ by < 1.3 mm, at about half our pixel size
    strand_step_m: float = 0.002
    plug_clearance_m: float = 0.025  # ours: jaws stay this far from a detected endpoint (the plug)
    max_px: float = 25.0  # ours: the requested pixel must have cable with depth this close
    wide_max_px: float = 60.0  # ours: the same for shakes, where any nearby cable will do
    candidate_stride: int = 3  # ours: every third strand pixel is scored (neighbours give the same grasp)
    min_axis_points: int = 5  # ours: strand points the local cable axis is fitted to
    off_axis_radii: float = 2.5  # ours: a point this many cable radii off the local axis is another strand
    off_height_radii: float = 2.0  # ours: as is one this many radii above or below the grasp
    trace_margin_px: int = 5  # ours: grasps along a visual trace stay this far short of where it stopped
    max_reach_checks: int = 12  # ours: candidates (best first) tried against the arms' reach before giving up

    def wide(self) -> GraspConfig:
        """The search for shakes, where any nearby cable point will do."""
        return replace(self, search_m=self.wide_search_m)


@dataclass(frozen=True)
class ReidemeisterConfig:
    separation_m: float = 1.2  # paper: pull the endpoints 1.2 m apart
    x_m: float = 0.35  # code: both arms to (0.4, ±0.6); the gate calls x 0.4 near-singular there, 0.35 is clear
    y_limit_m: float = 0.59  # ours: the kinematic gate's box ends at |y| = 0.6
    place_y_m: float = 0.42  # ours: lay the ends down this far out, inside the camera's view (|y| < 0.56)
    place_z_m: float = 0.02
    lift_m: float = 0.2  # code: z 0.2
    # ours: 0.1 m/s; at 0.2 m/s a dense figure-eight pulled by its ends tunnels through itself in MuJoCo
    speed_mps: float = 0.1
    # ours: the YuMi's torque-limit stop, for a pull that would stretch the cable (e.g. both grasps on one end)
    force_limit_n: float = 8.0


@dataclass(frozen=True)
class ShakeConfig:
    # paper: 0.7 m; there our gate finds joint 5 within 5° of its limit for most approaches, so 0.6 m (ours)
    lift_m: float = 0.6
    amplitude_rad: float = 1.0  # paper: 2 rad of wrist rotation, i.e. ±1 rad
    cycles: int = 3  # paper
    frequency_hz: float = 1.5  # paper (slowed to the wrist's velocity limit by the robot)
    radius_m: float = 0.1  # paper
    # code: shake at (0.4, ±0.35, 0.7); at 0.7 m up our gate finds joint 5 at its limit there, not at (0.3, ±0.2)
    station_xy_m: tuple[float, float] = (0.3, 0.2)
    # code: drop at (0.4, ∓0.2, 0.10), across the body; ours stays on the arm's own side near the middle
    drop_xy_m: tuple[float, float] = (0.4, 0.05)
    drop_z_m: float = 0.1
    endpoint_inset_m: float = 0.03  # ours: grasp this far along the cable from a detected endpoint
    lift_speed_mps: float = 0.3
    clear_m: float = 0.1  # ours: first lift straight up this far, clear of the cable around the grasp
    # ours: a shake point out of reach is replaced by the nearest reachable cable, searched in steps of this ...
    reach_step_m: float = 0.05
    reach_search_m: float = 0.4  # ... up to this far from it
    reach_tries: int = 12


@dataclass(frozen=True)
class PhysicalTracingConfig:
    segment_m: float = 0.1  # paper: 0.1 m segments (code 0.09)
    height_m: float = 0.45  # paper (code 0.5)
    grasp_gap_m: float = 0.1  # ours: the pulling arm pinches this far behind the sliding arm, along the cable
    pull_inset_m: float = 0.045  # ours: but no nearer the endpoint than this (clear of the plug)
    station_x_m: tuple[float, float] = (0.25, 0.5)  # ours: the held stretch is lifted above its grasp, within
    station_abs_y_m: float = 0.35  # these limits
    station_advance_m: float = 0.4  # ours: and moved up to this far along the slide to give the puller room
    station_step_m: float = 0.1  # ours: in steps of this
    fallback_station_xy_m: tuple[float, float] = (0.35, 0.0)  # ours: where to trace when no station fits
    fallback_station_advance_m: float = 0.2
    slide_margin_m: float = 0.03  # ours: the sliding grasp is at least a gap plus this from the endpoint
    ahead_min_px: int = 20  # ours: the visual trace must run this far past the grasp to set the slide direction
    ahead_min_m: float = 0.03  # ours: and the cable it saw there be this far from the grasp
    clear_m: float = 0.1  # ours: the arms first lift straight up this far from their grasps
    ahead_px: int = 100  # ours: the slide heads for the traced cable this far past the sliding grasp
    max_slide_angle_rad: float = 0.6  # ours: the slide stays within this of the robot's left-right axis
    min_behind_m: float = 0.35  # ours: the pulling arm must have at least this much room behind
    # ours: once the pulling arm is out of room, the caged sliding arm slides forward along the cable (the
    # paper's "slides along the cable") up to this far from its station before the pulling arm re-grasps
    slide_forward_m: float = 0.4
    max_behind_m: float = 0.6  # ours: the pulling arm re-grasps before it is this far behind the sliding arm
    regrasp_m: float = 0.2  # ours: and re-grasps this far behind it
    regrasp_swing_m: float = 0.15  # ours: the held stretch is laid down swung this far sideways
    regrasp_settle_s: float = 1.0  # ours: let the laid stretch come to rest before the frame is taken
    regrasp_forward_m: tuple[float, ...] = (0.0, 0.1, 0.2)  # ours: laid down this far forward, if the spot
    # straight down is out of reach
    regrasp_corridor_m: float = 0.015  # ours: a straight laid stretch lies within this of the line between the jaws
    regrasp_seed_m: float = 0.06  # ours: the gripper above the released jaws hides the cable this far round them
    regrasp_seed_tries: int = 3  # ours: strands seen round them tried as the laid stretch
    regrasp_min_strand_m: float = 0.05  # ours: shorter strands there are specks, not the stretch
    regrasp_jaws_m: float = 0.04  # ours: the laid stretch reaches the sliding arm's jaws within this of them
    regrasp_bowed_window_m: float = 0.08  # ours: along a bowed stretch, this close to regrasp_m of cable
    regrasp_min_along_m: float = 0.1  # ours: the re-grasp is this far from the sliding arm's jaws at least
    regrasp_end_clear_m: float = 0.05  # ours: and this far short of the pulling arm's
    regrasp_on_table_radii: float = 3.0  # ours: cable higher than this many radii lies on another strand
    regrasp_strand_pad_px: int = 20  # ours: the strand search reaches this far past the laid stretch
    regrasp_max_px: float = 3.0  # ours: the re-grasp is planned on the chosen cable pixel itself
    held_fraction: float = 0.85  # ours: lift the held stretch to this fraction of its length (never stretched)
    table_z_m: float = 0.01  # ours: height the held stretch is laid down at for a re-grasp
    pull_speed_mps: float = 0.1
    transfer_speed_mps: float = 0.2  # ours: the arms carry the held stretch at this speed
    settle_s: float = 2.0  # code: sleep 2 s after each pull "for the rope to settle"
    # ours: the paper's tracing has no force stop; this is the arm's torque-limit stand-in for a jammed plug or
    # knot (a pull starting against a settled cable reads 1.5–3 N in the simulator, so no lower)
    force_limit_n: float = 15.0
    jams_as_knot: int = 2  # ours: torque stops in a row (re-grasping between) that count as a knot
    max_segments: int = 45  # ours: 2.7 m / 0.1 m plus re-grasps and slipped segments
    cable_length_m: float = 2.7  # paper: the cable's length, known to the robot


@dataclass(frozen=True)
class IsolationConfig:
    deposit_xy_m: tuple[float, float] = (0.4, 0.0)  # ours: put the knot down in the middle of the workspace
    deposit_z_m: float = 0.03
    sweep_m: float = 0.25  # ours: the other arm drags the slack this far aside
    puller_gap_m: float = 0.15  # ours: the pulling arm stays this far behind the knot while it is laid down
    sweep_tries: int = 3  # ours: a sweep the arm cannot make is shortened in this many steps
    speed_mps: float = 0.2


@dataclass(frozen=True)
class DualCageConfig:
    separation_m: float = 1.0  # paper: pull the cages ~1 m apart, as far as kinematics allow
    min_separation_m: float = 0.4  # ours: a pull shorter than this is not worth making
    wiggles: int = 15  # paper
    wiggle_rad: float = 0.2  # paper
    lift_m: float = 0.05  # ours (code: z 0.15)
    speed_mps: float = 0.05  # paper: "slowly"
    force_limit_n: float = 3.0  # ours, as for tracing: above free sliding, below a jam
    separation_step_m: float = 0.05  # ours: a pull the arms cannot make is shortened by this until they can
    min_sideways: float = 0.5  # ours: the pull line's y component at least this, so each arm stays on its side


@dataclass(frozen=True)
class ReleaseConfig:
    """Letting go of the cable between primitives (ours: the paper's code opens, backs off and homes)."""

    lift_m: float = 0.05  # back off upward this far after opening
    settle_s: float = 0.5  # then hold still while the released cable settles


@dataclass(frozen=True)
class TimeCaps:
    tier0_s: float = 15 * 60.0  # paper
    tier1_s: float = 15 * 60.0
    tier2_s: float = 20 * 60.0

    def for_tier(self, tier: int) -> float:
        return (self.tier0_s, self.tier1_s, self.tier2_s)[tier]


@dataclass(frozen=True)
class SGTMConfig:
    grasp: GraspConfig = field(default_factory=GraspConfig)
    reidemeister: ReidemeisterConfig = field(default_factory=ReidemeisterConfig)
    shake: ShakeConfig = field(default_factory=ShakeConfig)
    tracing: PhysicalTracingConfig = field(default_factory=PhysicalTracingConfig)
    isolation: IsolationConfig = field(default_factory=IsolationConfig)
    dual_cage: DualCageConfig = field(default_factory=DualCageConfig)
    release: ReleaseConfig = field(default_factory=ReleaseConfig)
    caps: TimeCaps = field(default_factory=TimeCaps)
    max_consecutive_faults: int = 3  # ours: then the trial ends with failure mode F
    max_idle_decisions: int = 3  # ours: frames in a row on which no plan could be made end the trial ("stalled")
    free_speed_mps: float = 0.6  # code: moves without cable tension (the interface default, 0.6 m/s)
