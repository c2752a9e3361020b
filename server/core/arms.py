"""The two arms of the bilateral robot and the three jaw modes of the pinch-cage gripper (paper §IV-A)."""

from __future__ import annotations

import enum


class Arm(enum.StrEnum):
    LEFT = "left"
    RIGHT = "right"


class Grip(enum.StrEnum):
    """OPEN lets the cable go; CAGE closes the jaws loosely so the cable slides through; PINCH holds it fixed."""

    OPEN = "open"
    CAGE = "cage"
    PINCH = "pinch"
