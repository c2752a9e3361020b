"""The paper's start states (§V-A): tier 0 (no knot, dropped from 1.5 m), tier 1 (one knot), tier 2 (two knots).

A start state is reproducible from (tier, seed) plus optional overrides. The cable is laid out with its knots
isolated on the table and its ends held up, then dropped and settled under physics, as the paper randomises the
slack. Every state is checked with the topology ground truth and regenerated if it lacks the requested knots or
leaves the workspace.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from server.core import Knot, KnotSpec, SceneSpec, Tightness, sample_spec
from server.sim import curves, topology
from server.sim.cable import resample_polyline
from server.sim.world import World, WorldConfig, WorldState


class StartStateError(RuntimeError):
    """No valid start state was found within the attempt budget."""


@dataclass(frozen=True)
class TierConfig:
    """Start-state parameters; the paper's values (§V-A) are the defaults."""

    loose_diameter_m: tuple[float, float] = (0.12, 0.14)
    dense_diameter_m: tuple[float, float] = (0.06, 0.08)
    # Arclength of a knot per unit loop diameter: one loop (πD) plus the wraps of the knot.
    arclength_per_diameter: dict[Knot, float] = field(default_factory=lambda: {Knot.OVERHAND: 3.6, Knot.FIGURE8: 4.8})
    side_extra_m: tuple[float, float] = (0.08, 0.20)  # "side": free cable between the endpoint and the knot
    mid_from_end_m: float = 0.75  # knot centre this far along the cable from an endpoint
    center_from_end_m: float = 1.5
    # Tier 2. "near": less than this much cable between the two knots; "far": knot centres at least far_min_m
    # apart along the cable. (Two loose knots take more than 0.75 m of cable themselves, so near is a gap.)
    near_min_gap_m: float = 0.25
    near_max_m: float = 0.75
    far_min_m: float = 1.5
    tier0_drop_height_m: float = 1.5
    max_lift_m: float = 0.7  # how high a held end can go without lifting the knot
    coil_radius_m: float = 0.1  # slack beyond the lift lies coiled flat around the drop point
    settle_speed_mps: float = 0.01
    settle_max_s: float = 6.0
    min_clearance_radii: float = 2.2  # initial layouts keep strands at least this many radii apart
    max_attempts: int = 12
    # Where the held ends are dropped: inside the arms' reach (the YuMi reaches x <= 0.6 m at table height; the
    # camera sees to 0.84 m), as the paper's experimenters dropped them where the robot could work.
    drop_x_m: tuple[float, float] = (0.15, 0.62)


@dataclass
class StartState:
    """A settled start state, with the world left in it."""

    spec: SceneSpec
    world: World
    points: np.ndarray
    topology: topology.Topology
    attempts: int
    sim_time_s: float
    wall_s: float
    state: WorldState
    rejected: list[str] = field(default_factory=list)  # why earlier attempts were regenerated
    cached: bool = False  # loaded from the start-state cache instead of generated

    def summary(self) -> dict:
        cfg = self.world.cfg.cable
        return {
            "tier": self.spec.tier,
            "seed": self.spec.seed,
            "spec": self.spec.to_dict(),
            "n_vertices": cfg.n_vertices,
            "length_m": round(float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum()), 6),
            "nominal_length_m": cfg.length_m,
            "topology": self.topology.to_dict(),
            "attempts": self.attempts,
            "sim_time_s": round(self.sim_time_s, 4),
            "wall_s": round(self.wall_s, 3),
            "rejected": self.rejected,
            "cached": self.cached,
        }


# ------------------------------------------------------------------------------------------ layouts
@dataclass
class _Core:
    points: np.ndarray
    exit_dir: np.ndarray  # 2-D direction both exits leave toward

    @property
    def length(self) -> float:
        return curves.polyline_length(self.points)

    @property
    def extent(self) -> float:
        return float(np.ptp(self.points[:, :2], axis=0).max())


def _core(spec: KnotSpec, heading: float, cfg: TierConfig, r: float, rng: np.random.Generator) -> _Core:
    """A knot core centred on the origin with its exits toward ``heading``."""
    lo, hi = cfg.loose_diameter_m if spec.tightness is Tightness.LOOSE else cfg.dense_diameter_m
    diameter = rng.uniform(lo, hi)
    local = curves.knot_core_of_length(spec.kind, cfg.arclength_per_diameter[spec.kind] * diameter, r)
    # Local exits leave toward +y; turn them toward ``heading``.
    return _Core(curves.rotate_z(local, heading - np.pi / 2), np.array([np.cos(heading), np.sin(heading)]))


def _place(core: _Core, center: np.ndarray) -> _Core:
    return _Core(core.points + np.array([center[0], center[1], 0.0]), core.exit_dir)


def _lead(exit_pt: np.ndarray, direction: np.ndarray, length: float, r: float) -> np.ndarray:
    d = np.array([direction[0], direction[1], 0.0]) / np.linalg.norm(direction)
    end = exit_pt + length * d
    end[2] = r
    return np.linspace(exit_pt, end, 12)


def _tail(
    exit_pt: np.ndarray,
    out_dir: np.ndarray,
    length: float,
    drop: np.ndarray,
    cfg: TierConfig,
    r: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Cable from a knot exit to its endpoint: a lead, slack coiled flat on the table, then the end held up as high
    as it goes (at most ``max_lift_m``), about to be dropped."""
    lead_len = min(0.04, 0.5 * length)
    lead = _lead(exit_pt, out_dir, lead_len, r)
    rest = length - lead_len
    start = lead[-1]
    dist = float(np.linalg.norm(drop[:2] - start[:2]))
    if rest <= dist + 0.02:
        # A short tail just lies on the table toward the drop point.
        end = start[:2] + (drop[:2] - start[:2]) / max(dist, 1e-9) * 0.95 * rest
        return curves.concat(lead, curves.path_of_length(start, end, rest, r, rng))
    column_len = min(cfg.max_lift_m, rest - dist)
    table_len = rest - column_len
    coil_r = min(cfg.coil_radius_m, dist - 0.02)
    if table_len - dist < 0.05 or coil_r < 0.04:
        run = curves.path_of_length(start, drop, table_len, r, rng)
    else:
        toward = (start[:2] - drop[:2]) / dist
        entry = np.r_[drop[:2] + coil_r * toward, r]
        approach = np.linspace(start, entry, 20)
        coil = curves.flat_spiral(drop, entry, table_len - (dist - coil_r), r, rng)
        run = curves.concat(approach, coil)
    if column_len < 0.02:
        return curves.concat(lead, run)
    return curves.concat(lead, run, curves.hanging_column(run[-1], column_len, rng))


def _clip_to(ws_x: tuple[float, float], ws_y: tuple[float, float], p: np.ndarray, margin: float) -> np.ndarray:
    return np.array(
        [
            np.clip(p[0], ws_x[0] + margin, ws_x[1] - margin),
            np.clip(p[1], ws_y[0] + margin, ws_y[1] - margin),
            p[2] if len(p) > 2 else 0.0,
        ]
    )


def _layout(spec: SceneSpec, wcfg: WorldConfig, cfg: TierConfig, rng: np.random.Generator) -> np.ndarray:
    """An initial (pre-drop) cable curve for a spec, densely sampled, from the USB-A end to the micro-USB end."""
    r = wcfg.cable.radius_m
    L = wcfg.cable.length_m
    t = wcfg.table
    cx = (t.workspace_x_m[0] + t.workspace_x_m[1]) / 2
    cy = (t.workspace_y_m[0] + t.workspace_y_m[1]) / 2
    if spec.tier == 0:
        return _tier0_layout(L, r, np.array([cx, cy]), cfg, rng)
    heading = rng.uniform(-0.4, 0.4)  # exits point roughly away from the robot (+x)
    if spec.tier == 1:
        center = np.array([cx - 0.1 + rng.uniform(-0.04, 0.04), cy + rng.uniform(-0.12, 0.12)])
        core = _place(_core(spec.knots[0], heading, cfg, r, rng), center)
        c = core.length
        if spec.position == "side":
            near = rng.uniform(*cfg.side_extra_m)
        elif spec.position == "mid":
            near = cfg.mid_from_end_m - c / 2
        else:
            near = min(cfg.center_from_end_m, L - c / 2 - 0.1) - c / 2
        far = L - c - near
        if far < 0.05:
            raise StartStateError("knot too long for the requested position")
        # The core's start exit is on the -y side of the heading; put the measured end there.
        tail_start, tail_end = near, far
        cores = [core]
        middles: list[float] = []
    else:
        k1, k2 = spec.knots
        c1 = _core(k1, heading, cfg, r, rng)
        c2 = _core(k2, heading + rng.uniform(-0.3, 0.3), cfg, r, rng)
        half = (c1.length + c2.length) / 2
        if spec.separation == "near":
            middle = rng.uniform(cfg.near_min_gap_m, cfg.near_max_m - 0.05)
        else:
            lo, hi = cfg.far_min_m - half, min(L - 2 * half - 0.1, cfg.far_min_m + 0.3 - half)
            if hi <= lo:
                raise StartStateError("knots too long for the requested separation")
            middle = rng.uniform(lo, hi)
        min_apart = (c1.extent + c2.extent) / 2 + 0.04
        d_table = float(np.clip(0.7 * middle, min_apart, 0.5))
        if d_table > 0.8 * middle:
            raise StartStateError("cable between the knots too short to lay them apart")
        x0 = cx - 0.1 + rng.uniform(-0.03, 0.03)
        y0 = cy + rng.uniform(-0.05, 0.05)
        c1 = _place(c1, np.array([x0, y0 - d_table / 2]))
        c2 = _place(c2, np.array([x0, y0 + d_table / 2]))
        rest = L - c1.length - c2.length - middle
        if rest < 0.1:
            raise StartStateError("no cable left for the tails")
        tail_start = rng.uniform(0.3, 0.7) * rest
        tail_end = rest - tail_start
        cores = [c1, c2]
        middles = [middle]
    # Exits: the start exit lies on the -y side (heading rotated -90°), the end exit on the +y side.
    parts: list[np.ndarray] = []
    first = cores[0]
    side_out = np.array([np.sin(heading), -np.cos(heading)])  # toward -y
    drop_a = _clip_to(
        cfg.drop_x_m, t.workspace_y_m, np.r_[first.points[0, :2] + 0.25 * first.exit_dir + 0.10 * side_out, r], 0.14
    )
    tail_a = _tail(first.points[0], first.exit_dir + side_out, tail_start, drop_a, cfg, r, rng)
    parts.append(tail_a[::-1])
    for i, core in enumerate(cores):
        parts.append(core.points)
        if i < len(middles):
            nxt = cores[i + 1]
            lead_a = _lead(core.points[-1], core.exit_dir, 0.03, r)
            lead_b = _lead(nxt.points[0], nxt.exit_dir, 0.03, r)
            span = middles[i] - 0.06
            if span < 1.02 * np.linalg.norm(lead_b[-1, :2] - lead_a[-1, :2]):
                raise StartStateError("knots too far apart on the table for their separation")
            mid = curves.path_of_length(lead_a[-1], lead_b[-1], span, r, rng, side=core.exit_dir)
            parts.append(curves.concat(lead_a, mid, lead_b[::-1]))
    last = cores[-1]
    drop_b = _clip_to(
        cfg.drop_x_m, t.workspace_y_m, np.r_[last.points[-1, :2] + 0.25 * last.exit_dir - 0.10 * side_out, r], 0.14
    )
    parts.append(_tail(last.points[-1], last.exit_dir - side_out, tail_end, drop_b, cfg, r, rng))
    return curves.concat(*parts)


def _tier0_layout(L: float, r: float, center: np.ndarray, cfg: TierConfig, rng: np.random.Generator) -> np.ndarray:
    """Both ends held 1.5 m up, the cable hanging between them in a U (paper: tier 0)."""
    base = center + rng.uniform(-0.1, 0.1, size=2)
    sep = rng.uniform(0.04, 0.15)
    ang = rng.uniform(0, np.pi)
    off = 0.5 * sep * np.array([np.cos(ang), np.sin(ang)])
    arc_len = np.pi * sep / 2
    col_len = (L - arc_len) / 2
    # Pick the bottom height so the held ends are at the drop height.
    probe = curves.hanging_column(np.zeros(3), col_len, np.random.default_rng(rng.integers(1 << 30)))
    height = probe[-1, 2] - probe[0, 2]
    z0 = max(cfg.tier0_drop_height_m - height, 3 * r)
    a = np.r_[base - off, z0]
    b = np.r_[base + off, z0]
    col_a = curves.hanging_column(a, col_len, rng)
    col_b = curves.hanging_column(b, col_len, rng)
    th = np.linspace(np.pi, 0, 20)
    mid = np.array([base[0], base[1], z0])
    u = np.r_[off / np.linalg.norm(off), 0.0]
    arc = mid[None, :] + 0.5 * sep * (np.cos(th)[:, None] * u[None, :] - np.sin(th)[:, None] * np.array([0, 0, 1.0]))
    arc[0], arc[-1] = a, b
    return curves.concat(col_a[::-1], arc, col_b)


# ------------------------------------------------------------------------------------------- checks
def _expected_types(spec: SceneSpec) -> list[str]:
    return sorted(k.kind.knot_type for k in spec.knots)


def _in_workspace(points: np.ndarray, wcfg: WorldConfig) -> bool:
    t = wcfg.table
    return bool(
        (points[:, 0] >= t.workspace_x_m[0]).all()
        and (points[:, 0] <= t.workspace_x_m[1]).all()
        and (points[:, 1] >= t.workspace_y_m[0]).all()
        and (points[:, 1] <= t.workspace_y_m[1]).all()
        and (points[:, 2] > -0.005).all()
    )


def settle(world: World, cfg: TierConfig) -> float:
    """Step until the cable is at rest (or the time cap); returns the simulated seconds spent."""
    t0 = world.time
    chunk = 0.1
    while world.time - t0 < cfg.settle_max_s:
        world.settle(chunk)
        if not world.is_finite():
            raise StartStateError("physics diverged while settling")
        if float(np.abs(world.cable.velocities(world.data)).max()) < cfg.settle_speed_mps:
            break
    return world.time - t0


def generate(
    tier: int,
    seed: int,
    *,
    knot: str | None = None,
    tightness: str | None = None,
    position: str | None = None,
    separation: str | None = None,
    world_cfg: WorldConfig | None = None,
    cfg: TierConfig | None = None,
    world: World | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> StartState:
    """Build and settle a start state for (tier, seed); raises StartStateError if none is found.

    ``progress(attempt, max_attempts, note)`` is told about every attempt, so long generation shows progress.
    """
    cfg = cfg or TierConfig()
    spec = sample_spec(tier, seed, knot, tightness, position, separation)
    world = world or World(world_cfg)
    wcfg = world.cfg
    n = wcfg.cable.n_vertices
    r = wcfg.cable.radius_m
    expected = _expected_types(spec)
    t_wall = time.perf_counter()
    sim = 0.0
    problems: list[str] = []
    for attempt in range(1, cfg.max_attempts + 1):
        if progress is not None:
            progress(
                attempt,
                cfg.max_attempts,
                f"retrying: {problems[-1]}" if problems else "laying out and dropping the cable",
            )
        rng = np.random.default_rng([seed, tier, attempt])
        try:
            dense = _layout(spec, wcfg, cfg, rng)
        except StartStateError as e:
            problems.append(str(e))
            continue
        except ValueError as e:  # a curve builder could not fit the slack (e.g. the coil at a drop point)
            problems.append(f"layout does not fit: {e}")
            continue
        if spec.from_end == 1:
            dense = dense[::-1]
        pts = curves.trim_to_length(resample_polyline(dense, 8 * n), wcfg.cable.length_m, n)
        if curves.min_segment_distance(pts, 1) < cfg.min_clearance_radii * r:
            problems.append("initial layout has strands in contact")
            continue
        if sorted(topology.analyze(pts).knot_type.split("#")) != (expected or ["0_1"]):
            problems.append("initial layout has the wrong knots")
            continue
        world.reset()
        world.set_cable(pts)
        sim += settle(world, cfg)
        final = world.cable_points()
        if not _in_workspace(final, wcfg):
            lo, hi = final.min(axis=0), final.max(axis=0)
            problems.append(
                f"cable left the workspace (x {lo[0]:.2f}..{hi[0]:.2f}, y {lo[1]:.2f}..{hi[1]:.2f}, z min {lo[2]:.3f})"
            )
            continue
        topo = topology.analyze(final)
        got = sorted(t for _, _, t in topo.intervals)
        if got != expected:
            problems.append(f"settled topology {topo.knot_type} with {topo.n_knots} knots, wanted {expected}")
            continue
        return StartState(
            spec, world, final, topo, attempt, sim, time.perf_counter() - t_wall, world.save_state(), problems
        )
    raise StartStateError(
        f"tier {tier} seed {seed}: no valid start state in {cfg.max_attempts} attempts ({'; '.join(problems)})"
    )
