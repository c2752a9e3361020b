"""Overhead structured-light frames of the simulated workspace: depth, intensity, organized cloud, ground truth.

The cable (capsules between rod vertices, spheres for the plugs) and the grippers (their ring capsules and boxes)
are ray cast exactly (``raycast``); the table and the floor are analytic planes cached per camera. A PhoXi-like
sensor model then adds axial noise, quantisation, dropout at grazing angles and in projector shadows, and
intensity noise and blur. Ground truth comes from the noise-free buffers.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import mujoco
import numba
import numpy as np

from server.core import Arm
from server.sim import raycast
from server.sim.cable import CableConfig
from server.sim.camera import Camera, CameraConfig
from server.sim.world import TableConfig, World


class PixelKind(enum.IntEnum):
    """What a pixel shows in the ground-truth ``kind`` map."""

    FLOOR = 0
    TABLE = 1
    CABLE = 2
    LEFT_GRIPPER = 3
    RIGHT_GRIPPER = 4


@dataclass(frozen=True)
class SensorConfig:
    """PhoXi-like sensor model; every effect can be switched off with its parameter at 0."""

    depth_noise_m: float = 0.0005  # axial sigma at the reference range, growing with range squared
    depth_noise_range_m: float = 1.2
    depth_step_m: float = 0.0001  # quantisation of the delivered depth
    min_cos_incidence: float = 0.2  # no depth where the surface is steeper than ~78 deg to the ray
    shadow_bias_m: float = 0.002  # projector shadow test tolerance
    shadow_min_range_m: float = 0.5  # nearest a shadow caster comes to the projector (sizes its shadow map)
    shadows: bool = True
    # Intensity: albedo x (ambient + diffuse from the projector), 8-bit, Gaussian noise, 3 x 3 binomial blur.
    cable_albedo: float = 0.8  # light-gray braided cable
    connector_albedo: float = 0.7
    table_albedo: float = 0.05  # black foam
    floor_albedo: float = 0.2
    gripper_albedo: float = 0.25
    ambient: float = 0.6  # room light
    diffuse: float = 0.4  # the projector's light, which its shadows lose
    intensity_noise: float = 3.0  # sigma in gray levels
    blur: bool = True
    seed: int = 0
    background_variants: int = 3  # pre-drawn noisy empty-table frames, one picked per frame

    def __post_init__(self) -> None:
        if self.background_variants < 1:
            raise ValueError("background_variants must be at least 1")
        if self.shadow_min_range_m <= 0:
            raise ValueError("shadow_min_range_m must be positive")


@dataclass
class Capture:
    """One frame: what the sensor delivers, plus per-pixel ground truth from the simulator."""

    depth: np.ndarray  # H x W float32 metres along the optical axis, 0 = invalid
    gray: np.ndarray  # H x W uint8
    points: np.ndarray  # H x W x 3 float32, robot base frame, (0, 0, 0) where depth is invalid
    kind: np.ndarray  # H x W uint8 PixelKind, noise-free
    arclength: np.ndarray  # H x W float32 metres from the first (USB-A) end where kind is CABLE, else NaN
    true_depth: np.ndarray  # H x W float32, noise-free, every pixel
    camera: Camera
    timing_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class Primitives:
    """Geometry to draw: capsules (ax ay az bx by bz r), boxes (see raycast), and per-primitive labels."""

    capsules: np.ndarray
    boxes: np.ndarray
    kind: np.ndarray  # per capsule then per box
    s0: np.ndarray  # arclength at the capsule's a end (NaN if not cable)
    s1: np.ndarray
    albedo: np.ndarray


def cable_primitives(points: np.ndarray, cable: CableConfig, sensor: SensorConfig) -> Primitives:
    """Capsules between consecutive vertices plus a sphere per plug vertex, labelled with arclength."""
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    r = cable.radius_m
    caps = [np.column_stack([p[:-1], p[1:], np.full(n - 1, r)])]
    s0, s1 = [s[:-1]], [s[1:]]
    albedo = [np.full(n - 1, sensor.cable_albedo)]
    for end, conn in enumerate(cable.connectors):
        idx = np.arange(conn.n_vertices) if end == 0 else n - 1 - np.arange(conn.n_vertices)
        caps.append(np.column_stack([p[idx], p[idx], np.full(len(idx), conn.radius_m)]))
        s0.append(s[idx])
        s1.append(s[idx])
        albedo.append(np.full(len(idx), sensor.connector_albedo))
    caps_a = np.vstack(caps)
    return Primitives(
        caps_a,
        np.zeros((0, raycast.BOX_WIDTH)),
        np.full(len(caps_a), PixelKind.CABLE, np.uint8),
        np.concatenate(s0),
        np.concatenate(s1),
        np.concatenate(albedo),
    )


def gripper_primitives(world: World, sensor: SensorConfig) -> Primitives:
    """The grippers' capsules and boxes at their current poses (parked ring capsules fall outside the view)."""
    m, d = world.model, world.data
    caps, boxes, ckind, bkind = [], [], [], []
    for arm, h in world.grippers.items():
        k = PixelKind.LEFT_GRIPPER if arm is Arm.LEFT else PixelKind.RIGHT_GRIPPER
        for g in np.flatnonzero(m.geom_bodyid == h.body_id):
            pos = d.geom_xpos[g]
            mat = d.geom_xmat[g].reshape(3, 3)
            size = m.geom_size[g]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                axis = mat[:, 2] * size[1]
                caps.append([*(pos - axis), *(pos + axis), size[0]])
                ckind.append(k)
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                boxes.append([*pos, *mat.ravel(), *size[:3]])
                bkind.append(k)
    capsules = np.asarray(caps, dtype=np.float64).reshape(-1, raycast.CAPSULE_WIDTH)
    box_arr = np.asarray(boxes, dtype=np.float64).reshape(-1, raycast.BOX_WIDTH)
    nan = np.full(len(capsules), np.nan)
    return Primitives(
        capsules,
        box_arr,
        np.asarray(ckind + bkind, dtype=np.uint8),
        nan,
        nan.copy(),
        np.full(len(capsules) + len(box_arr), sensor.gripper_albedo),
    )


def merge(*parts: Primitives) -> Primitives:
    """One primitive list: all capsules (in order) then all boxes, labels aligned to that order."""
    nc = [len(p.capsules) for p in parts]
    kind = np.concatenate(
        [p.kind[:n] for p, n in zip(parts, nc, strict=True)] + [p.kind[n:] for p, n in zip(parts, nc, strict=True)]
    )
    albedo = np.concatenate(
        [p.albedo[:n] for p, n in zip(parts, nc, strict=True)] + [p.albedo[n:] for p, n in zip(parts, nc, strict=True)]
    )
    s0 = np.concatenate([p.s0 for p in parts])
    s1 = np.concatenate([p.s1 for p in parts])
    nb = sum(len(p.boxes) for p in parts)
    return Primitives(
        np.vstack([p.capsules for p in parts]),
        np.vstack([p.boxes for p in parts]),
        kind,
        np.concatenate([s0, np.full(nb, np.nan)]),
        np.concatenate([s1, np.full(nb, np.nan)]),
        albedo,
    )


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _sensor(
    dirty,
    lo,
    hi,
    o,
    rays,
    t_buf,
    prim,
    frac,
    cos_view,
    cos_light,
    shadowed,
    p_albedo,
    p_kind,
    p_s0,
    p_s1,
    bg_albedo,
    bg_kind,
    bg_cos_view,
    bg_cos_light,
    noise,
    noise2,
    ox,
    oy,
    sigma0,
    range0,
    step,
    min_cos,
    rmin,
    rmax,
    ambient,
    diffuse,
    gnoise,
    depth,
    points,
    gray_f,
    kind,
    arclength,
):  # pragma: no cover
    """Per pixel: ground-truth labels from the noise-free buffers, then the sensor's depth, cloud and intensity."""
    for v in range(t_buf.shape[0]):
        for u in range(lo[v], hi[v] + 1):
            if not dirty[v, u]:
                continue
            t = t_buf[v, u]
            i = prim[v, u]
            if i >= 0:
                alb = p_albedo[i]
                kind[v, u] = p_kind[i]
                arclength[v, u] = p_s0[i] + frac[v, u] * (p_s1[i] - p_s0[i])
                cv = cos_view[v, u]
                cl = cos_light[v, u]
            else:
                alb = bg_albedo[v, u]
                kind[v, u] = bg_kind[v, u]
                arclength[v, u] = np.nan
                cv = bg_cos_view[v, u]
                cl = bg_cos_light[v, u]
            sh = shadowed[v, u]
            lit = 0.0 if sh else max(cl, 0.0)  # the projector's light; room light (ambient) is not shadowed
            g = 255.0 * alb * (ambient + diffuse * lit)
            gray_f[v, u] = g + gnoise * noise2[v + oy, u + ox]
            if not (rmin <= t <= rmax and cv >= min_cos and not sh):
                depth[v, u] = 0.0
                points[v, u, 0] = 0.0
                points[v, u, 1] = 0.0
                points[v, u, 2] = 0.0
                continue
            r = t / range0
            d = t + sigma0 * r * r * noise[v + oy, u + ox]
            if step > 0.0:
                d = round(d / step) * step
            depth[v, u] = d
            points[v, u, 0] = o[0] + d * rays[v, u, 0]
            points[v, u, 1] = o[1] + d * rays[v, u, 1]
            points[v, u, 2] = o[2] + d * rays[v, u, 2]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _blur_to_u8(dirty, lo, hi, src, out, blur):  # pragma: no cover - compiled
    """3 x 3 binomial blur (1-2-1 both ways) of the dirty pixels whose whole neighbourhood is dirty; 8-bit out.

    Dirty regions carry a margin, so the pixels left out show only background, already in ``out``.
    """
    h, w = src.shape
    for v in range(h):
        for u in range(lo[v], hi[v] + 1):
            if not dirty[v, u]:
                continue
            if not blur:
                out[v, u] = np.uint8(min(255.0, max(0.0, src[v, u] + 0.5)))
                continue
            if v == 0 or u == 0 or v == h - 1 or u == w - 1:
                continue
            ok = True
            acc = 0.0
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    if not dirty[v + dv, u + du]:
                        ok = False
                    acc += (2.0 - abs(dv)) * (2.0 - abs(du)) * src[v + dv, u + du]
            if ok:
                out[v, u] = np.uint8(min(255.0, max(0.0, acc / 16.0 + 0.5)))


@dataclass(frozen=True)
class _Background:
    offset: tuple[int, int]  # (row, column) of the noise tiles this frame used
    depth: np.ndarray
    points: np.ndarray
    gray: np.ndarray


class Renderer:
    """Renders frames for one camera; caches the rays, the static background and the noise tiles."""

    NOISE_MARGIN = 64

    def __init__(
        self,
        camera: CameraConfig | Camera | None = None,
        sensor: SensorConfig | None = None,
        table: TableConfig | None = None,
        cable: CableConfig | None = None,
    ) -> None:
        self.camera = camera if isinstance(camera, Camera) else Camera(camera or CameraConfig())
        self.sensor = sensor or SensorConfig()
        self.table = table or TableConfig()
        self.cable = cable or CableConfig()
        self._rng = np.random.default_rng(self.sensor.seed)
        h, w = self.camera.shape
        m = self.NOISE_MARGIN
        self._noise = self._rng.standard_normal((h + m, w + m), dtype=np.float32)
        self._noise2 = self._rng.standard_normal((h + m, w + m), dtype=np.float32)
        self._background()
        # The projector's shadow map must cover everything the camera sees, though the projector sits to one side:
        # widen it by the offset's parallax at the nearest range a caster can have.
        off = np.asarray(self.camera.cfg.projector_offset_m)
        k = self.camera.intrinsics
        # A projector offset along +x sees the scene shifted toward -u: pad that side only.
        pad_u = int(np.ceil(abs(off[0]) * k.fx / self.sensor.shadow_min_range_m)) + 2
        pad_v = int(np.ceil(abs(off[1]) * k.fy / self.sensor.shadow_min_range_m)) + 2
        self._proj_center = (k.cx + (pad_u if off[0] > 0 else 0), k.cy + (pad_v if off[1] > 0 else 0))
        self._table_rect = np.array([*self.table.x_range_m, *self.table.y_range_m], dtype=np.float64)
        ph, pw = h + pad_v, w + pad_u
        self._scratch: dict[str, np.ndarray] = {
            "prim": np.empty((h, w), np.int32),
            "frac": np.empty((h, w), np.float32),
            "cos_view": np.empty((h, w), np.float32),
            "cos_light": np.empty((h, w), np.float32),
            "shadowed": np.empty((h, w), np.bool_),
            "proj_t": np.empty((ph, pw), np.float32),
            "proj_prim": np.empty((ph, pw), np.int32),
            "proj_f": np.empty((ph, pw), np.float32),
            "gray_f": np.empty((h, w), np.float32),
            "dirty": np.empty((h, w), np.bool_),
            "lo": np.empty(h, np.int64),
            "hi": np.empty(h, np.int64),
        }
        self._variants = self._make_variants(self.sensor.background_variants)

    def _background(self) -> None:
        """Depth, labels and shading of the table top and the floor, which never move."""
        cam, t = self.camera, self.table
        rays, o = cam.rays, cam.origin
        with np.errstate(divide="ignore", invalid="ignore"):
            t_table = (0.0 - o[2]) / rays[..., 2]
            t_floor = (t.floor_z_m - o[2]) / rays[..., 2]
        hit = o + t_table[..., None] * rays
        on_table = (
            (hit[..., 0] >= t.x_range_m[0])
            & (hit[..., 0] <= t.x_range_m[1])
            & (hit[..., 1] >= t.y_range_m[0])
            & (hit[..., 1] <= t.y_range_m[1])
            & (t_table > 0)
        )
        bg_t = np.where(on_table, t_table, np.where(t_floor > 0, t_floor, np.inf))
        self._bg_t = bg_t.astype(np.float32)
        self._bg_prim = np.where(on_table, -1, -2).astype(np.int32)
        p = o + bg_t[..., None] * rays
        to_light = cam.projector_origin - p
        to_light /= np.linalg.norm(to_light, axis=-1, keepdims=True)
        self._bg_cos_light = to_light[..., 2].astype(np.float32)  # plane normal is +z
        self._bg_cos_view = (np.abs(rays[..., 2]) / np.linalg.norm(rays, axis=-1)).astype(np.float32)
        s = self.sensor
        self._bg_albedo = np.where(on_table, s.table_albedo, s.floor_albedo).astype(np.float32)
        self._bg_kind = np.where(on_table, PixelKind.TABLE, PixelKind.FLOOR).astype(np.uint8)

    def render_world(self, world: World) -> Capture:
        """Frame of the world as it is now: cable, plugs and both grippers."""
        prims = merge(
            cable_primitives(world.cable_points(), world.cfg.cable, self.sensor), gripper_primitives(world, self.sensor)
        )
        return self.render(prims)

    def render_cable(self, points: np.ndarray) -> Capture:
        """Frame of a cable polyline alone (no grippers), e.g. a saved ``cable.npy``."""
        return self.render(cable_primitives(points, self.cable, self.sensor))

    def render(self, prims: Primitives) -> Capture:
        cam, s = self.camera, self.sensor
        k = cam.intrinsics
        h, w = cam.shape
        b = self._scratch
        t0 = time.perf_counter()
        caps = np.ascontiguousarray(prims.capsules, dtype=np.float64)
        boxes = np.ascontiguousarray(prims.boxes, dtype=np.float64)
        t_buf = self._bg_t.copy()
        np.copyto(b["prim"], self._bg_prim)
        raycast.cast(
            cam.origin,
            cam.rotation,
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            caps,
            boxes,
            cam.projector_origin,
            t_buf,
            b["prim"],
            b["frac"],
            b["cos_view"],
            b["cos_light"],
            True,
        )
        dirty = b["dirty"]
        dirty.fill(False)
        rects = raycast.affected_rects(
            cam.origin,
            cam.rotation,
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            cam.projector_origin,
            caps,
            boxes,
            self._table_rect,
            min(0.0, self.table.floor_z_m),
            w,
            h,
        )
        lo, hi = b["lo"], b["hi"]
        raycast.mark(rects, 3, dirty, lo, hi)
        t1 = time.perf_counter()
        shadowed = b["shadowed"]
        shadowed.fill(False)
        if s.shadows and len(caps) + len(boxes):
            proj_t = b["proj_t"]
            proj_t.fill(np.inf)
            pcx, pcy = self._proj_center
            raycast.cast(
                cam.projector_origin,
                cam.rotation,
                k.fx,
                k.fy,
                pcx,
                pcy,
                caps,
                boxes,
                cam.projector_origin,
                proj_t,
                b["proj_prim"],
                b["proj_f"],
                b["proj_f"],
                b["proj_f"],
                False,
            )
            raycast.shadow(
                cam.origin,
                cam.rays,
                t_buf,
                cam.projector_origin,
                cam.rotation,
                k.fx,
                k.fy,
                pcx,
                pcy,
                proj_t,
                s.shadow_bias_m,
                dirty,
                lo,
                hi,
                shadowed,
            )
        t2 = time.perf_counter()
        variant = self._variants[int(self._rng.integers(len(self._variants)))]
        depth, points, gray = variant.depth.copy(), variant.points.copy(), variant.gray.copy()
        kind, arclength = self._bg_kind.copy(), np.full((h, w), np.nan, dtype=np.float32)
        self._run_sensor(
            dirty, lo, hi, t_buf, b["prim"], shadowed, prims, variant.offset, depth, points, kind, arclength
        )
        _blur_to_u8(dirty, lo, hi, b["gray_f"], gray, s.blur)
        t3 = time.perf_counter()
        timing = {
            "raycast": (t1 - t0) * 1e3,
            "shadow": (t2 - t1) * 1e3,
            "sensor": (t3 - t2) * 1e3,
            "total": (t3 - t0) * 1e3,
        }
        return Capture(depth, gray, points, kind, arclength, t_buf, cam, timing)

    def _run_sensor(
        self,
        dirty: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        t_buf: np.ndarray,
        prim: np.ndarray,
        shadowed: np.ndarray,
        prims: Primitives,
        offset: tuple[int, int],
        depth: np.ndarray,
        points: np.ndarray,
        kind: np.ndarray,
        arclength: np.ndarray,
    ) -> None:
        cam, s, b = self.camera, self.sensor, self._scratch
        _sensor(
            dirty,
            lo,
            hi,
            cam.origin,
            cam.rays,
            t_buf,
            prim,
            b["frac"],
            b["cos_view"],
            b["cos_light"],
            shadowed,
            prims.albedo.astype(np.float32),
            prims.kind,
            prims.s0.astype(np.float32),
            prims.s1.astype(np.float32),
            self._bg_albedo,
            self._bg_kind,
            self._bg_cos_view,
            self._bg_cos_light,
            self._noise,
            self._noise2,
            offset[1],
            offset[0],
            s.depth_noise_m,
            s.depth_noise_range_m,
            s.depth_step_m,
            s.min_cos_incidence,
            cam.cfg.min_range_m,
            cam.cfg.max_range_m,
            s.ambient,
            s.diffuse,
            s.intensity_noise,
            depth,
            points,
            b["gray_f"],
            kind,
            arclength,
        )

    def _make_variants(self, n: int) -> list[_Background]:
        """A few noisy frames of the empty table; each frame starts from one and redraws only what changed."""
        h, w = self.camera.shape
        empty = Primitives(
            np.zeros((0, raycast.CAPSULE_WIDTH)),
            np.zeros((0, raycast.BOX_WIDTH)),
            np.zeros(0, np.uint8),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0),
        )
        everywhere = np.ones((h, w), dtype=np.bool_)
        lo, hi = np.zeros(h, np.int64), np.full(h, w - 1, np.int64)
        out = []
        for _ in range(n):
            oy, ox = (int(x) for x in self._rng.integers(0, self.NOISE_MARGIN, size=2))
            depth = np.zeros((h, w), np.float32)
            points = np.zeros((h, w, 3), np.float32)
            gray = np.zeros((h, w), np.uint8)
            self._run_sensor(
                everywhere,
                lo,
                hi,
                self._bg_t,
                self._bg_prim,
                np.zeros((h, w), np.bool_),
                empty,
                (oy, ox),
                depth,
                points,
                np.empty((h, w), np.uint8),
                np.empty((h, w), np.float32),
            )
            _blur_to_u8(everywhere, lo, hi, self._scratch["gray_f"], gray, self.sensor.blur)
            if self.sensor.blur:  # the frame border, which the 3 x 3 blur skips
                g = np.clip(self._scratch["gray_f"] + 0.5, 0, 255).astype(np.uint8)
                gray[[0, -1], :] = g[[0, -1], :]
                gray[:, [0, -1]] = g[:, [0, -1]]
            out.append(_Background((oy, ox), depth, points, gray))
        return out
