"""The pull-point benchmark: real dual-cage separations in the simulator, from each source's points."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from server.bench import pullpoints
from server.vision.learned.config import Role
from tests.helpers.models import untrained_model


@pytest.mark.slow
def test_one_seed_is_separated_from_the_oracles_and_a_networks_pull_points(tmp_path: Path) -> None:
    path = tmp_path / "pull.pt"
    sha = untrained_model(path, Role.PULLPOINTS)
    models = {"pullpoints": {"role": "pullpoints", "path": str(path), "sha256": sha, "label": "untrained"}}
    fig = pullpoints.run(1, 0, ("overhand",), ("oracle", "learned"), models=models)
    oracle, learned = fig["trials"]["oracle"][0], fig["trials"]["learned"][0]
    assert oracle["seed"] == learned["seed"] == 0 and oracle["knot"] == "overhand"
    assert oracle["error_px"] == [0.0, 0.0]  # the oracle is its own reference
    assert len(learned["pull_points"]) == 2 and all(e >= 0 for e in learned["error_px"])
    assert fig["summary"]["oracle"]["n"] == 1
    assert fig["summary"]["oracle"]["untied"] == 1  # measured: seed 0's loose overhand unties from the oracle's
    text = "\n".join(pullpoints.describe(fig))
    assert "oracle" in text and "learned" in text


def test_bad_arguments_are_named_not_traced() -> None:
    for args, msg in ((["--seeds", "0"], "--seeds must be at least 1"), (["--sources", "psychic"], "invalid choice")):
        res = subprocess.run(
            [sys.executable, "-m", "server.cli", "bench", "pullpoints", *args], capture_output=True, text=True
        )
        assert res.returncode == 2 and msg in res.stderr and "Traceback" not in res.stderr
