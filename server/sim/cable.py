"""The cable: a MuJoCo 4 one-dimensional flexcomp rod with USB connector pieces at both ends.

The rod is a discrete elastic rod (bend + twist) whose vertices are bodies with three slide joints each, so a
polyline is written into ``qpos`` as the displacement from the straight reference shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

# Collision bit masks shared by every geom in the world (contype/conaffinity).
TABLE_BIT = 1
CAGE_BIT = 2


@dataclass(frozen=True)
class ConnectorConfig:
    """A rigid plug at one cable end, modelled as spheres on the last vertices (orientation-free, jams a cage)."""

    name: str
    radius_m: float
    n_vertices: int
    mass_kg: float
    housing_width_m: float  # the flat housing's width: lying on it, the plug resists rolling about the cable


@dataclass(frozen=True)
class CableConfig:
    """Every physical parameter of the simulated cable; defaults model the paper's 2.7 m braided USB cable."""

    length_m: float = 2.7  # paper §V-B
    radius_m: float = 0.0025
    # 13.5 mm edges. Measured: loose and dense knots pulled 2.52 m apart by their ends kept their type 12/12 at
    # N = 201 and 7/12 at N = 151 (18 mm edges let tight strands slip through each other); piled RTF 2.3 vs 3.2.
    n_vertices: int = 201
    mass_kg: float = 0.07
    young_pa: float = 6e6  # EI = E·πr⁴/4 ≈ 1.8e-4 N·m², keeps loose loops open on the table
    poisson: float = 0.3
    elastic_damping: float = 0.005
    friction: float = 0.3
    contact_solref: tuple[float, float] = (0.005, 1.0)  # 2 x timestep, the stiffest MuJoCo allows
    contact_solimp: tuple[float, float, float] = (0.99, 0.9999, 0.001)
    contact_margin_m: float = 0.0  # > 0 thickens the collision rod: a buffer against tunnelling (10/12 at 1 mm)
    # The default edge equality is far too soft under gripper loads: near-hard impedance keeps the length within
    # 0.2 % at 2.4 N of tension (measured; 1.9 % with solimp 0.99, 0.999).
    edge_solref: tuple[float, float] = (0.005, 1.0)
    edge_solimp: tuple[float, float, float] = (0.9999, 0.9999, 0.001)
    connectors: tuple[ConnectorConfig, ConnectorConfig] = field(
        default=(
            ConnectorConfig("usb_a", radius_m=0.0065, n_vertices=2, mass_kg=0.006, housing_width_m=0.016),
            ConnectorConfig("micro_usb", radius_m=0.0050, n_vertices=2, mass_kg=0.003, housing_width_m=0.011),
        )
    )

    @property
    def spacing_m(self) -> float:
        return self.length_m / (self.n_vertices - 1)

    def __post_init__(self) -> None:
        if self.n_vertices < 4:
            raise ValueError("a cable needs at least 4 vertices")
        if self.length_m <= 0 or self.radius_m <= 0:
            raise ValueError("cable length and radius must be positive")


def _fmt(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:g}" for v in values)


def flexcomp_xml(cfg: CableConfig, z0: float) -> str:
    """The ``<flexcomp>`` element of a straight cable along x, centred on the origin at height ``z0``."""
    mask = TABLE_BIT | CAGE_BIT
    return f"""
    <flexcomp name="cable" type="grid" dim="1" count="{cfg.n_vertices} 1 1" spacing="{cfg.spacing_m:.9g} 1 1"
              pos="0 0 {z0:g}" radius="{cfg.radius_m:g}" mass="{cfg.mass_kg:g}" rgba="0.8 0.8 0.8 1">
      <contact selfcollide="auto" condim="3" friction="{cfg.friction:g}" contype="{mask}" conaffinity="{mask}"
               margin="{cfg.contact_margin_m:g}"
               solref="{_fmt(cfg.contact_solref)}" solimp="{_fmt(cfg.contact_solimp)}"/>
      <edge equality="true" solref="{_fmt(cfg.edge_solref)}" solimp="{_fmt(cfg.edge_solimp)}"/>
      <elasticity young="{cfg.young_pa:g}" poisson="{cfg.poisson:g}" damping="{cfg.elastic_damping:g}"/>
    </flexcomp>"""


def add_connectors(spec: mujoco.MjSpec, cfg: CableConfig) -> None:
    """Attach the plug spheres to the end vertex bodies of an already parsed flexcomp."""
    ends = (
        range(0, cfg.connectors[0].n_vertices),
        range(cfg.n_vertices - 1, cfg.n_vertices - 1 - cfg.connectors[1].n_vertices, -1),
    )
    for conn, idx in zip(cfg.connectors, ends, strict=False):
        for k, i in enumerate(idx):
            geom = spec.body(f"cable_{i}").add_geom()
            geom.name = f"{conn.name}_{k}"
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.size = [conn.radius_m, 0, 0]
            geom.mass = conn.mass_kg / conn.n_vertices
            geom.contype = TABLE_BIT | CAGE_BIT
            geom.conaffinity = TABLE_BIT | CAGE_BIT
            geom.friction = [cfg.friction, 0.005, 0.0001]
            geom.solref = list(cfg.contact_solref)
            geom.solimp = [*cfg.contact_solimp, 0.5, 2.0]
            geom.rgba = [0.2, 0.2, 0.25, 1] if k == 0 else [0.85, 0.85, 0.85, 1]


class CableIndex:
    """Addresses of the cable's vertex and twist degrees of freedom inside a compiled model."""

    def __init__(self, model: mujoco.MjModel, cfg: CableConfig) -> None:
        n = cfg.n_vertices
        self.n = n
        self.body_ids = np.array([model.body(f"cable_{i}").id for i in range(n)], dtype=np.int32)
        jnt = model.body_jntadr[self.body_ids]
        self.qpos_adr = np.asarray(model.jnt_qposadr[jnt], dtype=np.int64)
        self.dof_adr = np.asarray(model.jnt_dofadr[jnt], dtype=np.int64)
        self.reference = np.array(model.body_pos[self.body_ids], dtype=np.float64)
        twist = [j for j in range(model.njnt) if (model.joint(j).name or "").startswith("cable_twist")]
        self.twist_joint_ids = np.asarray(twist, dtype=np.int64)
        self.twist_qpos_adr = np.asarray(model.jnt_qposadr[twist], dtype=np.int64)
        self.twist_dof_adr = np.asarray(model.jnt_dofadr[twist], dtype=np.int64)
        # Slide joints of a vertex body are consecutive: x, y, z.
        self._qidx = (self.qpos_adr[:, None] + np.arange(3)[None, :]).ravel()
        self._vidx = (self.dof_adr[:, None] + np.arange(3)[None, :]).ravel()
        self.vel_idx = self._vidx

    def positions(self, data: mujoco.MjData) -> np.ndarray:
        """Vertex positions (N, 3) in metres, computed from qpos (valid without a forward pass)."""
        return self.reference + data.qpos[self._qidx].reshape(self.n, 3)

    def velocities(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self._vidx].reshape(self.n, 3)

    def set_positions(self, data: mujoco.MjData, points: np.ndarray) -> None:
        """Write a polyline into qpos and zero the cable's velocities and twist."""
        points = np.asarray(points, dtype=np.float64)
        if points.shape != (self.n, 3):
            raise ValueError(f"expected ({self.n}, 3) cable points, got {points.shape}")
        data.qpos[self._qidx] = (points - self.reference).ravel()
        data.qvel[self._vidx] = 0.0
        data.qpos[self.twist_qpos_adr] = 0.0
        data.qvel[self.twist_dof_adr] = 0.0

    def arclength(self, points: np.ndarray | None = None, data: mujoco.MjData | None = None) -> float:
        p = self.positions(data) if points is None else points
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """Resample a polyline to ``n`` vertices equally spaced in arclength."""
    points = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, k]) for k in range(3)], axis=1)
