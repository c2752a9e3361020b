"""The scene vocabulary of the paper's tiers (§V-A) and the specs built from it: what a start state contains, and
what a trial runs. Every layer names knots, tightness, positions and separations with these enums."""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass
from typing import Any, TypeVar, overload

import numpy as np


class Knot(enum.StrEnum):
    OVERHAND = "overhand"
    FIGURE8 = "figure8"

    @property
    def knot_type(self) -> str:
        """Rolfsen notation of the knot, as the topology ground truth names it."""
        return {Knot.OVERHAND: "3_1", Knot.FIGURE8: "4_1"}[self]

    @classmethod
    def of_knot_type(cls, knot_type: str) -> Knot | None:
        return next((k for k in cls if k.knot_type == knot_type), None)


class Tightness(enum.StrEnum):
    LOOSE = "loose"  # loop diameter 12-14 cm
    DENSE = "dense"  # 6-8 cm


class Position(enum.StrEnum):
    """Tier 1: where the knot lies along the cable."""

    SIDE = "side"
    MID = "mid"
    CENTER = "center"


class Separation(enum.StrEnum):
    """Tier 2: how much cable lies between the two knots."""

    NEAR = "near"
    FAR = "far"


TIERS = (0, 1, 2)
SCENE_FIELDS = ("knot", "tightness", "position", "separation")

E = TypeVar("E", bound=enum.StrEnum)


@overload
def parse_choice(kind: type[E], value: str, what: str) -> E: ...
@overload
def parse_choice(kind: type[E], value: str | None, what: str) -> E | None: ...
def parse_choice(kind: type[E], value: str | None, what: str) -> E | None:
    """``value`` as a member of ``kind``; a clear error naming the choices when it is none of them."""
    if value is None:
        return None
    try:
        return kind(value)
    except ValueError:
        raise ValueError(f"unknown {what} {value!r}; expected one of {', '.join(kind)}") from None


def _choose(kind: type[E], value: str | None, rng: np.random.Generator, what: str) -> E:
    if value is None:
        return kind(str(rng.choice([m.value for m in kind])))
    return parse_choice(kind, value, what)


@dataclass(frozen=True)
class KnotSpec:
    kind: Knot
    tightness: Tightness


@dataclass(frozen=True)
class SceneSpec:
    """What a start state contains, resolved from a (tier, seed) and any overrides."""

    tier: int
    seed: int
    knots: tuple[KnotSpec, ...] = ()
    position: Position | None = None  # tier 1
    separation: Separation | None = None  # tier 2
    from_end: int = 0  # which endpoint the position is measured from (0 = USB-A end, 1 = micro-USB end)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def cells(self) -> dict[str, str | None]:
        """The scene fields a trial row shows and the tables group by (tier 2's knot kinds joined by ``+``)."""
        kinds = sorted({k.kind.value for k in self.knots})
        return {
            "knot": "+".join(kinds) or None,
            "tightness": self.knots[0].tightness.value if self.knots else None,
            "position": self.position.value if self.tier == 1 and self.position else None,
            "separation": self.separation.value if self.tier == 2 and self.separation else None,
        }


def sample_spec(
    tier: int,
    seed: int,
    knot: str | None = None,
    tightness: str | None = None,
    position: str | None = None,
    separation: str | None = None,
) -> SceneSpec:
    """The scene a (tier, seed) stands for; overrides fix any choice. Pure: the same arguments, the same scene."""
    if tier not in TIERS:
        raise ValueError(f"tier must be 0, 1 or 2, got {tier}")
    rng = np.random.default_rng([seed, tier, 7])
    if tier == 0:
        return SceneSpec(tier=0, seed=seed)
    tight = _choose(Tightness, tightness, rng, "tightness")
    from_end = int(rng.integers(0, 2))
    if tier == 1:
        k = _choose(Knot, knot, rng, "knot")
        return SceneSpec(
            1, seed, (KnotSpec(k, tight),), position=_choose(Position, position, rng, "position"), from_end=from_end
        )
    ks = tuple(KnotSpec(_choose(Knot, knot, rng, "knot"), tight) for _ in range(2))
    return SceneSpec(2, seed, ks, separation=_choose(Separation, separation, rng, "separation"), from_end=from_end)


@dataclass(frozen=True)
class TrialSpec:
    """What a trial runs: the start state (tier, seed, scene overrides), the policy and the perception backend."""

    tier: int
    seed: int = 0
    knot: Knot | None = None
    tightness: Tightness | None = None
    position: Position | None = None
    separation: Separation | None = None
    policy: str = "sgtm1"
    perception: str = "classical"
    backend: str = "sim"
    time_cap_s: float | None = None  # None: the paper's cap for the tier

    def __post_init__(self) -> None:
        if self.tier not in TIERS:
            raise ValueError(f"tier must be 0, 1 or 2, got {self.tier}")
        for name, kind in (
            ("knot", Knot),
            ("tightness", Tightness),
            ("position", Position),
            ("separation", Separation),
        ):
            object.__setattr__(self, name, parse_choice(kind, getattr(self, name), name))

    def scene(self) -> SceneSpec:
        return sample_spec(self.tier, self.seed, self.knot, self.tightness, self.position, self.separation)

    def to_dict(self) -> dict[str, Any]:
        return {k: (v.value if isinstance(v, enum.Enum) else v) for k, v in asdict(self).items()}
