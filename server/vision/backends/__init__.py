"""Perception backends behind one interface; ``make`` builds one by name."""

from __future__ import annotations

from server.vision.backends.base import PerceptionBackend, PerceptionConfig
from server.vision.backends.classical import ClassicalPerception
from server.vision.backends.learned import LearnedConfig, LearnedPerception
from server.vision.backends.oracle import OracleConfig, OraclePerception

BACKENDS: dict[str, type[PerceptionBackend]] = {
    ClassicalPerception.name: ClassicalPerception,
    OraclePerception.name: OraclePerception,
    LearnedPerception.name: LearnedPerception,
}


def register(cls: type[PerceptionBackend]) -> type[PerceptionBackend]:
    """Add a backend (the learned networks register themselves here)."""
    BACKENDS[cls.name] = cls
    return cls


def make(name: str, **kwargs) -> PerceptionBackend:
    if name not in BACKENDS:
        raise ValueError(f"unknown perception backend {name!r}; choose from {', '.join(sorted(BACKENDS))}")
    return BACKENDS[name](**kwargs)


__all__ = [
    "BACKENDS",
    "ClassicalPerception",
    "LearnedConfig",
    "LearnedPerception",
    "OracleConfig",
    "OraclePerception",
    "PerceptionBackend",
    "PerceptionConfig",
    "make",
    "register",
]
