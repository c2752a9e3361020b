"""The physical-tracing stop condition on simulated tracing views (paper §IV-C) and on constructed clouds."""

import numpy as np
import pytest

from server.bench.perception import to_frame
from server.core import CameraModel
from server.sim import tracing_views
from server.vision.backends import make
from server.vision.frame import Frame
from server.vision.percept import Keypoint, StopDecision
from server.vision.stop_condition import StopConditionConfig, crop_corners, evaluate


def _ends(view) -> list[Keypoint]:
    p = view.world.cable_points()
    return [Keypoint((0.0, 0.0), 1.0, tuple(p[i])) for i in (0, -1)]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("kind", "knot", "seed", "expected"),
    [
        ("knot", "figure8", 0, StopDecision.KNOT),
        ("knot", "overhand", 0, StopDecision.KNOT),
        ("straight", None, 1, StopDecision.STRAIGHT),
        ("endpoint", None, 2, StopDecision.ENDPOINT),
    ],
)
def test_stop_condition_on_dangled_views(renderer, kind, knot, seed, expected):
    view = tracing_views.build(kind, seed, knot=knot)
    assert view.gripper[2] == pytest.approx(0.45, abs=0.01)
    frame = to_frame(renderer.render_world(view.world))
    result = make("classical").stop_condition(frame, view.gripper, view.front, view.remaining_m, _ends(view))
    assert result.decision is expected, result.to_dict()
    if kind == "endpoint":
        assert view.remaining_m <= 0.4
    if kind == "knot":
        assert max(result.components) > 1 and result.n_points >= result.knot_points_needed


def _frame_with(points: np.ndarray) -> Frame:
    """A 200 x 200 frame whose organized cloud is ``points`` (H x W x 3), seen from 0.75 m above a gripper."""
    h, w = points.shape[:2]
    t = np.eye(4)
    t[:3, :3] = np.diag([1.0, -1.0, -1.0])
    t[:3, 3] = [0.0, 0.0, 1.2]
    cam = CameraModel(2210.0, 2210.0, w / 2, h / 2, w, h, t)
    depth = np.where(np.any(points != 0, axis=-1), 1.0, 0.0).astype(np.float32)
    return Frame(depth, np.zeros((h, w), np.uint8), points.astype(np.float32), cam)


def _cloud(blobs: list[tuple[float, float, int]]) -> np.ndarray:
    """Columns of points ahead of a gripper at (0, 0, 0.45) sliding along +x: (y offset, z top, n pixels)."""
    pts = np.zeros((200, 200, 3))
    col = 0
    for y, z, n in blobs:
        rows = int(np.ceil(n / 20))
        for r in range(rows):
            for c in range(20):
                if r * 20 + c < n:
                    pts[10 + r, col + c] = [0.02 + 0.0001 * c, y, 0.45 + z - 0.0004 * r]
        col += 24  # a gap of 4 pixels: separate components
    return pts


def test_constructed_clouds_follow_the_paper_thresholds():
    g = np.array([0.0, 0.0, 0.45])
    front = np.array([1.0, 0.0, 0.0])
    cfg = StopConditionConfig()
    # Reference density (fx = 2210 at 0.75 m): the paper's 1000 and 2000 points apply unscaled.
    one = _frame_with(_cloud([(0.0, -0.005, 1500)]))
    assert evaluate(one, g, front, 2.0, [], cfg).decision is StopDecision.STRAIGHT  # one component, < 2000
    two = _frame_with(_cloud([(0.0, -0.005, 600), (0.03, -0.005, 600)]))
    res = evaluate(two, g, front, 2.0, [], cfg)
    assert res.decision is StopDecision.KNOT and res.knot_points_needed == 1000
    few = _frame_with(_cloud([(0.0, -0.005, 300), (0.03, -0.005, 300)]))
    assert evaluate(few, g, front, 2.0, [], cfg).decision is StopDecision.STRAIGHT  # < 1000 points
    dense = _frame_with(_cloud([(0.0, -0.005, 2100)]))
    assert evaluate(dense, g, front, 2.0, [], cfg).decision is StopDecision.KNOT
    behind = _frame_with(_cloud([(0.0, -0.005, 600), (0.03, -0.005, 600)]))
    assert evaluate(behind, g, -front, 2.0, [], cfg).decision is StopDecision.STRAIGHT  # the crop is ahead only


def test_endpoints_count_only_near_the_gripper_and_near_the_end():
    g = np.array([0.0, 0.0, 0.45])
    frame = _frame_with(_cloud([]))
    near = [Keypoint((0, 0), 1.0, (0.03, 0.01, 0.42))]
    far = [Keypoint((0, 0), 1.0, (0.2, 0.0, 0.45))]
    f = np.array([1.0, 0.0, 0.0])
    assert evaluate(frame, g, f, 0.3, near).decision is StopDecision.ENDPOINT
    assert evaluate(frame, g, f, 0.5, near).decision is StopDecision.STRAIGHT  # > 0.4 m left: ignored
    assert evaluate(frame, g, f, 0.3, far).decision is StopDecision.STRAIGHT


def test_thresholds_scale_with_point_density():
    cfg = StopConditionConfig()
    assert cfg.density_scale(2210, 2210, 0.75) == pytest.approx(1.0)
    assert cfg.density_scale(1105, 1105, 0.75) == pytest.approx(0.25)
    assert cfg.density_scale(2210, 2210, 1.5) == pytest.approx(0.25)


def test_the_logged_crop_is_the_box_the_points_are_counted_in():
    """Points just inside the corners of ``crop_corners`` count; points just outside do not."""
    cfg = StopConditionConfig()
    g = np.array([0.1, 0.2, 0.45])
    front = np.array([0.0, 2.0, 0.0])  # sliding along +y
    corners = crop_corners(g, front, cfg)
    assert corners.shape == (8, 3)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    assert hi - lo == pytest.approx([cfg.crop_width_m, cfg.crop_length_m, cfg.crop_depth_m])
    assert lo[1] == pytest.approx(g[1] + cfg.crop_front_offset_m) and hi[2] == pytest.approx(g[2])
    inside = np.zeros((40, 40, 3), np.float32)
    inside[10:30, 10:30] = (lo + hi) / 2 + np.array([0.0, 0.0, -0.001])
    outside = inside.copy()
    outside[10:30, 10:30] = hi + 0.002
    for pts, n in ((inside, 400), (outside, 0)):
        assert evaluate(_frame_with(pts), g, front, 2.0, [], cfg).n_points == n
