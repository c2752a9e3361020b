"""Friction against the cable spinning about its own axis, which MuJoCo's rod leaves out.

The flexcomp rod keeps twist in per-edge joints that no contact acts on: contacts push the vertices, never the
edges' spin, so twist in a cable lying on the table or held in a cage relaxes at once. A real cable's surface
slides over whatever presses on it when it spins, so each contact resists the spin of its edge with a Coulomb
torque μ·N·r (friction coefficient of that contact, its normal force, the cable's radius). A flat connector
housing lying on the table resists rolling by its weight times half its width. These torques become the twist
joints' ``frictionloss``, updated from the contact forces as the contacts change.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from server.sim.cable import CableConfig, CableIndex


@dataclass(frozen=True)
class TorsionConfig:
    enabled: bool = True
    gravity_mps2: float = 9.81


class TwistFriction:
    """Per-edge spin friction from the current contacts, written into the twist joints' frictionloss."""

    def __init__(
        self, model: mujoco.MjModel, cable: CableIndex, cfg: CableConfig, torsion: TorsionConfig | None = None
    ) -> None:
        self.cfg = torsion or TorsionConfig()
        self.radius = cfg.radius_m
        self.dofs = cable.twist_dof_adr
        self.n_edges = len(self.dofs)
        self.flex_id = 0
        self.table_geoms = {model.geom("table").id, model.geom("floor").id}
        # Connector spheres: the edge each one spins with, and the housing's rolling resistance on the table.
        self._plug_geom: dict[int, tuple[int, float]] = {}
        for conn, edge in zip(cfg.connectors, (0, self.n_edges - 1), strict=True):
            for k in range(conn.n_vertices):
                gid = model.geom(f"{conn.name}_{k}").id
                self._plug_geom[gid] = (edge, conn.mass_kg * self.cfg.gravity_mps2 * conn.housing_width_m / 2)
        self.torque = np.zeros(self.n_edges)

    def update(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Recompute every edge's spin-friction torque from the contacts of the last step."""
        if not self.cfg.enabled:
            return
        tq = np.zeros(self.n_edges)
        n = data.ncon
        if n:
            c = data.contact
            adr = c.efc_address[:n]
            normal = np.where(adr >= 0, data.efc_force[np.maximum(adr, 0)], 0.0)
            spin = c.friction[:n, 0] * np.maximum(normal, 0.0) * self.radius
            flex, elem = c.flex[:n], c.elem[:n]
            for side in (0, 1):
                on = flex[:, side] == self.flex_id
                np.add.at(tq, elem[on, side], spin[on])
            if self._plug_geom:
                geoms = c.geom[:n]
                for i in np.flatnonzero(
                    np.isin(geoms[:, 0], list(self._plug_geom)) | np.isin(geoms[:, 1], list(self._plug_geom))
                ):
                    g0, g1 = int(geoms[i, 0]), int(geoms[i, 1])
                    plug, other = (g0, g1) if g0 in self._plug_geom else (g1, g0)
                    if other in self.table_geoms and normal[i] > 0:
                        edge, roll = self._plug_geom[plug]
                        tq[edge] = max(tq[edge], roll)
        self.torque = tq
        model.dof_frictionloss[self.dofs] = tq


def edge_twist(points: np.ndarray, plastic: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The rod's twist at each interior vertex (rad): the turn of the material frame from one edge to the next,
    after parallel transport across the vertex. The rod keeps, per edge, a reference tangent and director in its
    frame state (``mjSTATE_PLASTIC``); the twist joint angle turns the material frame from that director."""
    t = np.diff(points, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    n = len(t)
    ref = plastic[: 6 * n].reshape(n, 6)[:, 3:]
    d = ref - (ref * t).sum(axis=1)[:, None] * t
    d /= np.linalg.norm(d, axis=1)[:, None]
    e2 = np.cross(t, d)
    m = np.cos(theta)[:, None] * d + np.sin(theta)[:, None] * e2
    # Parallel transport m_{k-1} from t_{k-1} to t_k: rotate about t_{k-1} x t_k by the angle between them.
    t0, t1, m0 = t[:-1], t[1:], m[:-1]
    axis = np.cross(t0, t1)
    s = np.linalg.norm(axis, axis=1)
    c = (t0 * t1).sum(axis=1)
    axis = np.where(s[:, None] > 1e-12, axis / np.maximum(s, 1e-12)[:, None], 0.0)
    ang = np.arctan2(s, c)[:, None]
    moved = (
        m0 * np.cos(ang)
        + np.cross(axis, m0) * np.sin(ang)
        + axis * (axis * m0).sum(axis=1)[:, None] * (1 - np.cos(ang))
    )
    return np.arctan2((np.cross(moved, m[1:]) * t1).sum(axis=1), (moved * m[1:]).sum(axis=1))
