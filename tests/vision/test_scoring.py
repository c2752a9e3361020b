"""Matching detections to ground truth."""

import pytest

from server.vision.percept import Keypoint, KnotDetection
from server.vision.scoring import Confusion, Counts, iou, match_endpoints, match_knots


def kp(u, v):
    return Keypoint((u, v), 1.0)


def knot(box, cls="overhand"):
    return KnotDetection(box, cls, 1.0, ((0, 0), (1, 1)))


def test_endpoint_matching_is_one_to_one_within_10_px():
    assert match_endpoints([kp(0, 0), kp(3, 0)], [kp(1, 0)]) == (1, 1, 0)
    assert match_endpoints([kp(0, 0)], [kp(11, 0)]) == (0, 1, 1)
    assert match_endpoints([], [kp(1, 1)]) == (0, 0, 1)


def test_knot_matching_by_iou_with_and_without_class():
    a = (0, 0, 10, 10)
    assert iou(a, a) == 1.0
    assert iou(a, (5, 0, 15, 10)) == pytest.approx(50 / 150)
    assert match_knots([knot((0, 0, 10, 10))], [knot((1, 0, 11, 10))]) == (1, 0, 0)
    assert match_knots([knot((0, 0, 10, 10))], [knot((5, 0, 15, 10))]) == (0, 1, 1)
    assert match_knots([knot((0, 0, 10, 10), "figure8")], [knot((0, 0, 10, 10))], with_class=True) == (0, 1, 1)


def test_counts_and_confusion():
    c = Counts()
    c.add(3, 1, 2)
    assert c.precision == 0.75 and c.recall == 0.6
    assert Counts().to_dict()["precision"] is None
    m = Confusion()
    m.add("knot", "knot")
    m.add("knot", "straight")
    assert m.to_dict() == {"knot": {"knot": 1, "straight": 1}}
