"""The paper's visual tracing stops at the first crossing and backs off 100 px (paper §IV-C)."""

import numpy as np
import pytest

from server.vision.percept import TraceEnd
from server.vision.segmentation import segment
from server.vision.tracing import VisualTracingConfig, trace

from .conftest import frame_of, lead_into_curl


@pytest.mark.parametrize("lead_m", [0.2, 0.35])
def test_trace_stops_at_the_first_crossing_and_backs_off(renderer, lead_m):
    pts = lead_into_curl(lead_m=lead_m)
    frame, _ = frame_of(renderer, pts)
    (crossing,) = frame.truth["crossings"]
    start = frame.truth["endpoints"][0]["px"]
    result = trace(segment(frame.gray), start)
    assert result.end is TraceEnd.CROSSING
    # It stops where the loop comes back over the lead, not before (the loop's own arc) and not after.
    assert np.linalg.norm(np.array(result.stop_px) - crossing["px"]) < 15
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(result.path, axis=0), axis=1))])
    assert s[-1] > 100
    k = int(np.argmin(np.linalg.norm(result.path - result.grasp_px, axis=1)))
    assert s[-1] - s[k] == pytest.approx(100, abs=3)
    # The slide direction points along the cable toward the crossing.
    toward = np.array(result.stop_px) - result.grasp_px
    assert np.dot(result.direction, toward / np.linalg.norm(toward)) > 0.9
    assert np.linalg.norm(result.direction) == pytest.approx(1.0)


def test_trace_of_an_uncrossed_cable_runs_to_the_other_end(renderer):
    t = np.linspace(0, 0.5, 201)
    pts = np.column_stack([0.3 + t * 0.6, -0.2 + t * 0.8, np.full(201, 0.0025)])
    frame, _ = frame_of(renderer, pts)
    a, b = (e["px"] for e in frame.truth["endpoints"])
    result = trace(segment(frame.gray), a)
    assert result.end is TraceEnd.END_OF_MASK
    assert np.linalg.norm(result.path[-1] - b) < 12


def test_trace_from_a_pixel_off_the_cable_is_an_error(renderer):
    frame, _ = frame_of(renderer, lead_into_curl())
    with pytest.raises(ValueError, match="no cable pixel"):
        trace(segment(frame.gray), (5.0, 5.0), VisualTracingConfig())
