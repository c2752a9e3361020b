"""The learned backend on a rendered frame, with untrained networks (what is checked is the wiring, not the
accuracy): every role from its model, any role left to the classical detector, and a missing or mismatched
model refused by name."""

from __future__ import annotations

from pathlib import Path

import pytest

from server.vision.backends import LearnedConfig, LearnedPerception, make
from server.vision.learned.config import DecodeConfig, Role
from server.vision.learned.model_file import ModelFileError
from server.vision.learned.shipped import ModelRef
from tests.helpers.models import untrained_model
from tests.vision.conftest import frame_of, lead_into_curl


@pytest.fixture(scope="module")
def refs(tmp_path_factory) -> dict[Role, ModelRef]:
    folder = tmp_path_factory.mktemp("models")
    out = {}
    for role in Role:
        sha = untrained_model(folder / f"{role.value}.pt", role)
        out[role] = ModelRef(role, folder / f"{role.value}.pt", sha, role.value)
    return out


def test_every_role_from_its_model(renderer, refs) -> None:
    frame, _ = frame_of(renderer, lead_into_curl())
    eager = LearnedConfig(decode=DecodeConfig(endpoint_threshold=0.0, knot_threshold=0.0, max_detections=3))
    p = make("learned", learned=eager, models=refs)
    percept = p.perceive(frame)
    assert len(percept.endpoints) == 3 and len(percept.knots) == 3  # untrained: every peak passes threshold 0
    h, w = frame.shape
    for k in percept.knots:
        x0, y0, x1, y1 = k.box
        assert 0 <= x0 < x1 <= w - 1 and 0 <= y0 < y1 <= h - 1 and k.cls in ("overhand", "figure8")
        assert all(0 <= u < w and 0 <= v < h for u, v in k.pull_points)
    assert set(percept.timing_ms) >= {"endpoints", "knots", "total"}
    assert p.describe()["knots"]["sha256"] == refs[Role.KNOTS].sha256
    assert [e.px for e in p.endpoints(frame)] == [e.px for e in percept.endpoints]


def test_roles_left_to_the_classical_detector(renderer, refs) -> None:
    frame, _ = frame_of(renderer, lead_into_curl())
    classical = make("classical").perceive(frame)
    mixed = LearnedPerception(
        learned=LearnedConfig(endpoints="classical", knots="classical", pull_points="analytic"), models={}
    )
    got = mixed.perceive(frame)
    assert [e.px for e in got.endpoints] == [e.px for e in classical.endpoints]
    assert [k.box for k in got.knots] == [k.box for k in classical.knots]
    only_knots = LearnedPerception(learned=LearnedConfig(endpoints="classical", pull_points="analytic"), models=refs)
    assert set(only_knots.describe()) == {"knots"}


def test_a_missing_or_mismatched_model_is_refused(tmp_path: Path, refs) -> None:
    with pytest.raises(ValueError, match="no pullpoints model"):
        LearnedPerception(models={r: refs[r] for r in (Role.ENDPOINTS, Role.KNOTS)})
    swapped = {**refs, Role.KNOTS: ModelRef(Role.KNOTS, refs[Role.ENDPOINTS].path, None)}
    with pytest.raises(ValueError, match="holds a model for endpoints, not for knots"):
        LearnedPerception(models=swapped)
    wrong_sha = {**refs, Role.KNOTS: ModelRef(Role.KNOTS, refs[Role.KNOTS].path, "0" * 64)}
    with pytest.raises(ModelFileError, match="does not match"):
        LearnedPerception(models=wrong_sha)
