"""Pinch-cage grippers: dynamic bodies on position actuators carrying a closed ring of capsules (paper §IV-A).

OPEN lets the cable go; CAGE closes the ring so the cable slides through and cannot fall out; PINCH adds a
``connect`` equality to the nearest cable vertex so the cable is held fixed at the grasp point.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from server.core import Arm
from server.sim.cable import CAGE_BIT


@dataclass(frozen=True)
class GripperConfig:
    """Gripper body, actuator and ring geometry. Gains from the measured prototype (design/simulation.md)."""

    mass_kg: float = 0.5
    inertia: float = 1e-3
    kp: float = 3000.0
    kv: float = 80.0
    wrist_kp: float = 20.0
    wrist_kv: float = 0.6
    wrist_inertia: float = 2e-4
    ring_capsule_radius_m: float = 0.003  # >= 3 mm so the 2.5 mm cable cannot tunnel through
    ring_gap_m: float = 0.008  # inner opening of the closed cage
    ring_friction: float = 0.2  # a little friction so a hanging loop does not drain through the cage
    # Stiff ring contacts (MuJoCo's default 20 ms is soft enough for a plug to squeeze through the cage).
    contact_solref: str = "0.005 1"
    contact_solimp: str = "0.99 0.9999 0.001"
    force_range_n: float = 400.0
    home_left: tuple[float, float, float] = (0.30, 0.35, 0.40)
    home_right: tuple[float, float, float] = (0.30, -0.35, 0.40)

    @property
    def ring_half_size_m(self) -> float:
        return self.ring_gap_m / 2 + self.ring_capsule_radius_m


def gripper_xml(arm: Arm, cfg: GripperConfig) -> str:
    """Body XML of one gripper. Local frame: x = jaw opening, y = cable passage, z = up (approach is -z)."""
    h = cfg.ring_half_size_m
    r = cfg.ring_capsule_radius_m
    n = arm.value
    ring = [
        (f"{-h} 0 {h}", f"{h} 0 {h}"),
        (f"{-h} 0 {-h}", f"{h} 0 {-h}"),
        (f"{-h} 0 {-h}", f"{-h} 0 {h}"),
        (f"{h} 0 {-h}", f"{h} 0 {h}"),
    ]
    ring_geoms = "\n".join(
        f'<geom name="{n}_ring_{k}" type="capsule" fromto="{a} {b}" size="{r}" contype="{CAGE_BIT}" '
        f'conaffinity="{CAGE_BIT}" friction="{cfg.ring_friction} 0.005 0.0001" solref="{cfg.contact_solref}" '
        f'solimp="{cfg.contact_solimp}" mass="0" rgba="0.9 0.9 0.9 1" group="1"/>'
        for k, (a, b) in enumerate(ring)
    )
    big = 10.0
    rgba = "0.2 0.4 0.9 1" if arm is Arm.LEFT else "0.9 0.3 0.2 1"
    return f"""
    <body name="{n}_gripper" pos="0 0 0" gravcomp="1">
      <joint name="{n}_x" type="slide" axis="1 0 0" range="-{big} {big}" damping="0"/>
      <joint name="{n}_y" type="slide" axis="0 1 0" range="-{big} {big}"/>
      <joint name="{n}_z" type="slide" axis="0 0 1" range="-{big} {big}"/>
      <inertial pos="0 0 0" mass="{cfg.mass_kg}" diaginertia="{cfg.inertia} {cfg.inertia} {cfg.inertia}"/>
      <body name="{n}_wrist" gravcomp="1">
        <joint name="{n}_wrist" type="hinge" axis="0 0 1" damping="0.01"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="{cfg.wrist_inertia} {cfg.wrist_inertia} {cfg.wrist_inertia}"/>
        {ring_geoms}
        <geom name="{n}_finger_a" type="box" pos="{-h - 0.004} 0 0.03" size="0.003 0.008 0.03" contype="0"
              conaffinity="0" mass="0" rgba="{rgba}" group="1"/>
        <geom name="{n}_finger_b" type="box" pos="{h + 0.004} 0 0.03" size="0.003 0.008 0.03" contype="0"
              conaffinity="0" mass="0" rgba="{rgba}" group="1"/>
        <geom name="{n}_palm" type="box" pos="0 0 0.075" size="0.02 0.012 0.015" contype="0" conaffinity="0"
              mass="0" rgba="{rgba}" group="1"/>
        <site name="{n}_tcp" pos="0 0 0" size="0.002"/>
      </body>
    </body>"""


def actuator_xml(arm: Arm, cfg: GripperConfig) -> str:
    n = arm.value
    f = cfg.force_range_n
    slides = "\n".join(
        f'<position name="{n}_{ax}_act" joint="{n}_{ax}" kp="{cfg.kp}" kv="{cfg.kv}" '
        f'forcerange="-{f} {f}" forcelimited="true"/>'
        for ax in "xyz"
    )
    return slides + (f'\n<position name="{n}_wrist_act" joint="{n}_wrist" kp="{cfg.wrist_kp}" kv="{cfg.wrist_kv}"/>')


def equality_xml(arm: Arm, anchor_body: str, twist_joint: str) -> str:
    """Inactive pinch constraints, retargeted to the grasped vertex when the gripper pinches.

    ``connect`` holds the grasp point; the joint equality holds the rod's twist at the grasp to the wrist angle,
    so a pinch resists torsion and a wrist roll can put twist into the cable.
    """
    n = arm.value
    return (
        f'<connect name="{n}_pinch" body1="{n}_wrist" body2="{anchor_body}" anchor="0 0 0" active="false" '
        f'solref="0.005 1" solimp="0.99 0.999 0.001"/>'
        f'<joint name="{n}_twist" joint1="{twist_joint}" joint2="{n}_wrist" polycoef="0 0 0 0 0" active="false" '
        f'solref="0.01 1"/>'
    )


class GripperHandle:
    """Addresses of one gripper inside the compiled model."""

    def __init__(self, model: mujoco.MjModel, arm: Arm) -> None:
        n = arm.value
        self.arm = arm
        self.body_id = model.body(f"{n}_wrist").id
        self.qpos_adr = np.array([model.joint(f"{n}_{a}").qposadr[0] for a in ("x", "y", "z", "wrist")])
        self.dof_adr = np.array([model.joint(f"{n}_{a}").dofadr[0] for a in ("x", "y", "z", "wrist")])
        self.act_ids = np.array([model.actuator(f"{n}_{a}_act").id for a in ("x", "y", "z", "wrist")])
        self.ring_geoms = np.array([model.geom(f"{n}_ring_{k}").id for k in range(4)])
        self.eq_id = model.equality(f"{n}_pinch").id
        self.twist_eq_id = model.equality(f"{n}_twist").id
        self.site_id = model.site(f"{n}_tcp").id

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """(x, y, z, yaw) of the tool centre point."""
        return np.array(data.qpos[self.qpos_adr], dtype=np.float64)
