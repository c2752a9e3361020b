"""Configs of the learned perception networks: which architecture plays each role, at what input size, and how it
trains. Paper values are marked "paper" (design/paper-and-anchors.md §3), the original code's "code", ours "ours"."""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any


class Role(enum.StrEnum):
    """What a network detects."""

    ENDPOINTS = "endpoints"
    KNOTS = "knots"
    PULLPOINTS = "pullpoints"


class Arch(enum.StrEnum):
    """The architectures a role can use: the paper's (for a lab with a GPU) and our compact CPU defaults."""

    FCN_RESNET50 = "fcn_resnet50"  # paper: endpoints, a fully-convolutional ResNet-50 with a Gaussian heatmap
    MASKRCNN_RESNET50_FPN = "maskrcnn_resnet50_fpn"  # paper: knots, Mask R-CNN R50-FPN with class
    RESNET34_CASCADE = "resnet34_cascade"  # paper: pull points, two ResNet-34 heatmap stages (code: Resnet34_8s)
    COMPACT_HEATMAP = "compact_heatmap"  # ours: ResNet-18 to stride 16, decoded to stride 4, heatmap + offset
    COMPACT_CENTERNET = "compact_centernet"  # ours: the same trunk, a centre heatmap per class + offset + size
    COMPACT_CASCADE = "compact_cascade"  # ours: two small ResNet-18 heatmap stages on the knot crop


PAPER_ARCH: dict[Role, Arch] = {
    Role.ENDPOINTS: Arch.FCN_RESNET50,
    Role.KNOTS: Arch.MASKRCNN_RESNET50_FPN,
    Role.PULLPOINTS: Arch.RESNET34_CASCADE,
}
DEFAULT_ARCH: dict[Role, Arch] = {
    Role.ENDPOINTS: Arch.COMPACT_HEATMAP,
    Role.KNOTS: Arch.COMPACT_CENTERNET,
    Role.PULLPOINTS: Arch.COMPACT_CASCADE,
}
ROLE_ARCHS: dict[Role, tuple[Arch, ...]] = {
    Role.ENDPOINTS: (Arch.COMPACT_HEATMAP, Arch.FCN_RESNET50),
    Role.KNOTS: (Arch.COMPACT_CENTERNET, Arch.MASKRCNN_RESNET50_FPN),
    Role.PULLPOINTS: (Arch.COMPACT_CASCADE, Arch.RESNET34_CASCADE),
}
#: The knot classes a network predicts, in channel order (the labelling document's ``other`` is trained as a knot of
#: unknown class only by the box; it has no channel).
KNOT_CLASSES: tuple[str, ...] = ("overhand", "figure8")


@dataclass(frozen=True)
class NetConfig:
    """One network: its role, architecture and input."""

    role: Role
    arch: Arch
    # ours: whole frames are seen at a quarter size (258 x 193 of the PhoXi's 1032 x 772), the 2-core CPU
    # budget; the offset head keeps sub-cell positions. A knot crop is resized to a square of ``crop_px``.
    input_scale: float = 0.25
    crop_px: int = 96  # ours (paper 200): the CPU budget; the knot is still ~1 px per 1.5 mm
    crop_margin: float = 0.25  # ours: the knot box grows by this fraction on each side before cropping
    width: int = 64  # ours: channels of the compact decoder
    sigma_px: float = 8.0  # paper (code): Gaussian sigma of a heatmap target, in full-frame (or crop) pixels

    def __post_init__(self) -> None:
        if self.arch not in ROLE_ARCHS[self.role]:
            allowed = ", ".join(a.value for a in ROLE_ARCHS[self.role])
            raise ValueError(f"architecture {self.arch.value!r} cannot detect {self.role.value}; choose {allowed}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["role"], d["arch"] = self.role.value, self.arch.value
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NetConfig:
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        kw["role"], kw["arch"] = Role(d["role"]), Arch(d["arch"])
        return cls(**kw)

    @classmethod
    def default(cls, role: Role, arch: Arch | None = None) -> NetConfig:
        arch = arch or DEFAULT_ARCH[role]
        cfg = cls(role, arch)
        if arch in PAPER_ARCH.values():
            cfg = replace(cfg, input_scale=1.0, crop_px=200)  # paper: full frames and 200 x 200 crops
        return cfg


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentations that fit a top-down gray camera (ours; the code used contrast, add, flips and ±30° affine)."""

    flip: bool = True
    rot90: bool = True
    brightness: float = 0.15  # ± fraction of full scale
    contrast: float = 0.2  # ± fraction
    noise_std: float = 0.02  # of full scale
    scale: float = 0.1  # ± fraction, about the image centre


@dataclass(frozen=True)
class TrainConfig:
    """One training run (ours unless marked; the code trained with Adam lr 1e-4, wd 1e-4, batch 16)."""

    epochs: int = 30
    batch_size: int = 8
    lr: float = 1e-3  # ours: from random initialisation the code's 1e-4 is too slow for a CPU budget
    # ours: the rate falls along a half cosine to ``lr_floor`` x ``lr`` over the run's steps, so a short CPU run
    # ends on small, settling steps ("constant" keeps ``lr`` throughout, as the code did)
    lr_schedule: str = "cosine"
    lr_floor: float = 0.05
    weight_decay: float = 1e-4  # code
    seed: int = 0
    val_fraction: float = 0.2
    max_minutes: float | None = None
    threads: int | None = None  # torch intra-op threads; None keeps torch's choice
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def lr_at(self, step: int, total_steps: int) -> float:
        """The learning rate of optimiser step ``step`` (0-based) of ``total_steps``."""
        if self.lr_schedule == "constant" or total_steps <= 1:
            return self.lr
        u = min(max(step / (total_steps - 1), 0.0), 1.0)
        return self.lr * (self.lr_floor + (1.0 - self.lr_floor) * 0.5 * (1.0 + math.cos(math.pi * u)))

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError("epochs must be at least 1")
        if self.batch_size < 1:
            raise ValueError("batch size must be at least 1")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError("the validation fraction must lie in [0, 1)")
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(f"unknown learning-rate schedule {self.lr_schedule!r}; choose cosine or constant")
        if not 0.0 <= self.lr_floor <= 1.0:
            raise ValueError("the learning-rate floor is a fraction of the rate, in [0, 1]")
        if self.max_minutes is not None and self.max_minutes <= 0:
            raise ValueError("--max-minutes must be positive")


@dataclass(frozen=True)
class DecodeConfig:
    """Turning network outputs into detections (ours)."""

    endpoint_threshold: float = 0.3
    knot_threshold: float = 0.3  # the operating threshold that knot precision and recall are reported at
    max_detections: int = 16
    endpoint_match_px: float = 8.0  # issue 16: endpoint precision and recall at 8 px
    pull_match_px: float = 10.0  # issue 16: a pull point is right within 10 px
