"""The classical backend on rendered frames: segmentation, endpoints, knots from crossing structure."""

import numpy as np
import pytest

from server.bench.perception import to_frame
from server.sim import labels, tiers
from server.sim.render import PixelKind
from server.vision.backends import make
from server.vision.backends.base import PerceptionConfig
from server.vision.capture_folder import truth_from_labels
from server.vision.knots import KnotConfig
from server.vision.scoring import iou, match_endpoints
from server.vision.segmentation import segment
from tests.sim import manipulation as m

from .conftest import frame_of, lead_into_curl


def test_segmentation_matches_the_cable_pixels(renderer):
    frame, cap = frame_of(renderer, lead_into_curl())
    mask = segment(frame.gray)
    truth = cap.kind == PixelKind.CABLE
    assert np.count_nonzero(mask & truth) / np.count_nonzero(mask | truth) > 0.8


@pytest.mark.parametrize("seed", [0, 1])
def test_finds_both_endpoints_of_an_uncluttered_cable(renderer, seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 201)
    a = rng.uniform(0.15, 0.3)
    pts = np.column_stack([0.45 + 0.2 * np.sin(2 * np.pi * a * t * 3), -0.45 + 0.9 * t, np.full(201, 0.0025)])
    frame, _ = frame_of(renderer, pts)
    found = make("classical").perceive(frame)
    truth = truth_from_labels(frame.truth)
    assert match_endpoints(found.endpoints, truth.endpoints) == (2, 0, 0)
    for e in found.endpoints:  # with 3-D points on the table
        assert e.point is not None and -0.005 < e.point[2] < 0.02
    assert found.knots == []


def test_finds_the_knot_of_a_tier1_scene_with_pull_points_inside(renderer):
    # Seed 2 (box IoU 0.94); seed 3, used before the start states kept their ends in reach, now scores 0.47-0.63
    # depending on the sensor-noise draw.
    state = tiers.generate(1, 2, knot="figure8")
    cap = renderer.render_world(state.world)
    lab = labels.scene_labels(state.points, state.topology, cap, state.world.cfg.cable)
    found = make("classical").perceive(to_frame(cap, lab))
    (gt,) = lab["knots"]
    best = max(found.knots, key=lambda k: iou(k.box, gt["box"]))
    assert iou(best.box, gt["box"]) >= 0.5
    assert best.cls == "figure8"
    mask = segment(cap.gray)
    for u, v in best.pull_points:
        assert best.box[0] <= u <= best.box[2] and best.box[1] <= v <= best.box[3]
        assert mask[int(v), int(u)]  # on the cable
    assert set(found.timing_ms) >= {"segment", "skeleton", "endpoints", "knots", "total"}


def test_slack_crossing_itself_in_a_tier0_pile_is_not_a_knot(renderer):
    """Seed 27's pile has crossing clusters the detector called knots before it counted the branches leaving them
    (9 crossings with 9 branches leaving, 3 with 5); a knot is one strand in and out."""
    state = tiers.generate(0, 27)
    frame = to_frame(renderer.render_world(state.world))
    assert make("classical").perceive(frame).knots == []
    uncounted = make("classical", cfg=PerceptionConfig(knots=KnotConfig(max_exits=99)))
    assert len(uncounted.perceive(frame).knots) >= 1  # the clusters are there: the branch count rejects them


def test_an_end_under_a_gripper_is_not_an_endpoint(renderer):
    state, end = m.gripper_over_last_end()
    cap = renderer.render_world(state.world)
    found = make("classical").perceive(to_frame(cap))
    uv, _ = cap.camera.project(end)
    assert all(np.linalg.norm(np.array(e.px) - uv) > 15 for e in found.endpoints)
