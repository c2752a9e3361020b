"""The oracle backend reproduces ground truth, and degrades it exactly as configured."""

import pytest

from server.vision.backends import BACKENDS, OracleConfig, OraclePerception, make
from server.vision.capture_folder import truth_from_labels
from server.vision.scoring import match_endpoints, match_knots

from .conftest import frame_of, lead_into_curl


@pytest.fixture(scope="module")
def frame(renderer):
    from server.bench.perception import to_frame
    from server.sim import labels, tiers

    state = tiers.generate(1, 3)
    cap = renderer.render_world(state.world)
    return to_frame(cap, labels.scene_labels(state.points, state.topology, cap, state.world.cfg.cable))


def test_oracle_returns_the_ground_truth(frame):
    found = make("oracle").perceive(frame)
    truth = truth_from_labels(frame.truth)
    assert match_endpoints(found.endpoints, truth.endpoints) == (2, 0, 0)
    assert match_knots(found.knots, truth.knots, with_class=True) == (1, 0, 0)
    assert all(e.point is not None for e in found.endpoints)


def test_misses_false_positives_and_noise(frame):
    none = OraclePerception(oracle=OracleConfig(endpoint_miss_rate=1.0, knot_miss_rate=1.0)).perceive(frame)
    assert none.endpoints == [] and none.knots == []
    noisy = OraclePerception(oracle=OracleConfig(endpoint_false_positives=3.0, knot_false_positives=2.0, seed=1))
    counts = [len(noisy.perceive(frame).endpoints) for _ in range(30)]
    assert sum(counts) / 30 == pytest.approx(2 + 3.0, abs=0.9)
    jitter = OraclePerception(oracle=OracleConfig(pixel_noise_px=4.0)).perceive(frame)
    truth = truth_from_labels(frame.truth)
    assert match_endpoints(jitter.endpoints, truth.endpoints, radius_px=20)[0] == 2


def test_oracle_needs_ground_truth_and_sane_rates(renderer):
    f, _ = frame_of(renderer, lead_into_curl())
    bare = type(f)(f.depth, f.gray, f.points, f.camera)
    with pytest.raises(ValueError, match="ground truth"):
        make("oracle").perceive(bare)
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        OracleConfig(endpoint_miss_rate=1.5)
    with pytest.raises(ValueError, match="unknown perception backend"):
        make("learned-v9")
    assert {"classical", "oracle"} <= set(BACKENDS)
