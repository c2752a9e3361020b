"""Every SGTM parameter, named once, with the paper's value as its default (the original code's where the paper
is silent, marked "code"; ours where neither says, marked "ours"). design/paper-and-anchors.md §4–§7."""

from __future__ import annotations

from dataclasses import dataclass, field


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


@dataclass(frozen=True)
class TracingConfig:
    segment_m: float = 0.1  # paper: 0.1 m segments (code 0.09)
    height_m: float = 0.45  # paper (code 0.5)
    grasp_gap_m: float = 0.1  # ours: the pulling arm pinches this far behind the sliding arm, along the cable
    pull_inset_m: float = 0.045  # ours: but no nearer the endpoint than this (clear of the plug)
    station_x_m: tuple[float, float] = (0.25, 0.5)  # ours: the held stretch is lifted above its grasp, within
    station_abs_y_m: float = 0.35  # these limits
    station_advance_m: float = 0.4  # ours: and moved up to this far along the slide to give the puller room
    ahead_px: int = 100  # ours: the slide heads for the traced cable this far past the sliding grasp
    max_slide_angle_rad: float = 0.6  # ours: the slide stays within this of the robot's left-right axis
    min_behind_m: float = 0.35  # ours: the pulling arm must have at least this much room behind
    max_behind_m: float = 0.6  # ours: the pulling arm re-grasps before it is this far behind the sliding arm
    regrasp_m: float = 0.2  # ours: and re-grasps this far behind it
    regrasp_swing_m: float = 0.15  # ours: the held stretch is laid down swung this far sideways
    regrasp_settle_s: float = 1.0  # ours: let the laid stretch come to rest before the frame is taken
    regrasp_corridor_m: float = 0.015  # ours: on the laid stretch, within this of the line between the jaws
    held_fraction: float = 0.85  # ours: lift the held stretch to this fraction of its length (never stretched)
    table_z_m: float = 0.01  # ours: height the held stretch is laid down at for a re-grasp
    pull_speed_mps: float = 0.1
    settle_s: float = 2.0  # code: sleep 2 s after each pull "for the rope to settle"
    # ours: the paper's tracing has no force stop; this is the arm's torque-limit stand-in for a jammed plug or
    # knot (a pull starting against a settled cable reads 1.5–3 N in the simulator, so no lower)
    force_limit_n: float = 15.0
    jams_as_knot: int = 1  # ours: torque stops in a row (re-grasping between) that count as a knot
    max_segments: int = 45  # ours: 2.7 m / 0.1 m plus re-grasps and slipped segments
    cable_length_m: float = 2.7  # paper: the cable's length, known to the robot


@dataclass(frozen=True)
class IsolationConfig:
    deposit_xy_m: tuple[float, float] = (0.4, 0.0)  # ours: put the knot down in the middle of the workspace
    deposit_z_m: float = 0.03
    sweep_m: float = 0.25  # ours: the other arm drags the slack this far aside
    speed_mps: float = 0.2


@dataclass(frozen=True)
class DualCageConfig:
    separation_m: float = 1.0  # paper: ~1 m, as far as kinematics allow
    min_separation_m: float = 0.4  # ours: below this the pull is not worth making
    wiggles: int = 15  # paper
    wiggle_rad: float = 0.2  # paper
    lift_m: float = 0.05  # ours (code: z 0.15)
    speed_mps: float = 0.05  # paper: "slowly"
    force_limit_n: float = 3.0  # ours, as for tracing: above free sliding, below a jam
    reach_x_m: tuple[float, float] = (0.2, 0.55)  # ours: where the gate accepts both arms at table height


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
    tracing: TracingConfig = field(default_factory=TracingConfig)
    isolation: IsolationConfig = field(default_factory=IsolationConfig)
    dual_cage: DualCageConfig = field(default_factory=DualCageConfig)
    caps: TimeCaps = field(default_factory=TimeCaps)
    max_consecutive_faults: int = 3  # ours: then the trial ends with failure mode F
    free_speed_mps: float = 0.3  # ours: moves without cable tension (code default 0.6 m/s)
