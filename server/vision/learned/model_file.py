"""Files of trained networks: resumable training checkpoints and the model files the registry serves, each checked
by its sha256 before torch reads it. Writes go to a temporary file and are renamed, so a crash leaves the old one."""

from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import torch
from torch import nn

from server.vision.learned import nets
from server.vision.learned.config import DecodeConfig, NetConfig, Role

MODEL_FORMAT = "sgtm-model/1"
CHECKPOINT_FORMAT = "sgtm-checkpoint/1"


class ModelFileError(ValueError):
    """A model or checkpoint file that cannot be used: missing, corrupt, of another format, or not what its
    sha256 says."""


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _atomic_save(obj: dict[str, Any], path: Path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(obj, buf)
    data = buf.getvalue()
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return hashlib.sha256(data).hexdigest()


def _load(path: Path, fmt: str, sha256: str | None) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such file")
    if sha256 is not None:
        actual = sha256_of(path)
        if actual != sha256:
            raise ModelFileError(f"{path}: sha256 {actual} does not match the expected {sha256}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several types for a truncated or foreign file
        raise ModelFileError(f"{path}: not a readable torch file ({e.__class__.__name__})") from e
    if not isinstance(obj, dict) or obj.get("format") != fmt:
        raise ModelFileError(f"{path}: not an {fmt} file")
    return obj


@dataclass
class ModelFile:
    """A trained network of one role: its config, the weights of each stage and what it was trained on."""

    net: NetConfig
    states: list[dict[str, torch.Tensor]]
    meta: dict[str, Any] = field(default_factory=dict)  # training run, dataset hash, seed, code, metrics

    def save(self, path: Path) -> str:
        """Writes the file; returns its sha256."""
        return _atomic_save(
            {"format": MODEL_FORMAT, "net": self.net.to_dict(), "states": self.states, "meta": self.meta}, path
        )

    @classmethod
    def load(cls, path: Path, sha256: str | None = None) -> ModelFile:
        obj = _load(path, MODEL_FORMAT, sha256)
        try:
            net = NetConfig.from_dict(obj["net"])
            states = list(obj["states"])
        except (KeyError, TypeError, ValueError) as e:
            raise ModelFileError(f"{path}: bad model header ({e})") from e
        if len(states) != nets.stages(net):
            raise ModelFileError(f"{path}: {len(states)} stage(s) of weights, {net.arch.value} has {nets.stages(net)}")
        return cls(net, states, dict(obj.get("meta") or {}))

    def decode(self, base: DecodeConfig) -> DecodeConfig:
        """``base`` with this model's operating threshold (chosen on its validation images) for its role."""
        th = self.meta.get("threshold")
        if th is None:
            return base
        if self.net.role is Role.ENDPOINTS:
            return replace(base, endpoint_threshold=float(th))
        if self.net.role is Role.KNOTS:
            return replace(base, knot_threshold=float(th))
        return base

    def networks(self, device: str = "cpu") -> list[nn.Module]:
        """The networks with these weights, in eval mode."""
        out = []
        for stage, state in enumerate(self.states, start=1):
            m = nets.build(self.net, stage)
            try:
                m.load_state_dict(state)
            except RuntimeError as e:
                raise ModelFileError(f"weights do not fit {self.net.arch.value} stage {stage}: {e}") from e
            out.append(m.to(device).eval())
        return out


def save_checkpoint(path: Path, state: dict[str, Any]) -> str:
    """A resumable training state (weights, optimiser, position, history)."""
    return _atomic_save({"format": CHECKPOINT_FORMAT, **state}, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    return _load(path, CHECKPOINT_FORMAT, None)
