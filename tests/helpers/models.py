"""Model files for registry and backend tests: untrained networks of each role, saved as ``sgtm train`` saves them."""

from __future__ import annotations

from pathlib import Path

import torch

from server.vision.learned import nets
from server.vision.learned.config import NetConfig, Role
from server.vision.learned.model_file import ModelFile


def untrained_model(path: Path, role: Role, seed: int = 0, **meta) -> str:
    """A randomly initialised model of ``role``'s compact network at ``path``; returns its sha256."""
    net = NetConfig.default(role)
    torch.manual_seed(seed)
    states = [nets.build(net, s).state_dict() for s in range(1, nets.stages(net) + 1)]
    return ModelFile(net, states, {"seed": seed, "metrics": {"note": "untrained"}, **meta}).save(path)
