"""Shared fixtures: frames rendered by the simulator, as perception receives them."""

import numpy as np
import pytest

from server.bench.perception import to_frame
from server.sim import curves, labels
from server.sim.render import Renderer
from server.sim.topology import analyze


@pytest.fixture(scope="session")
def renderer():
    return Renderer()


def lead_into_curl(lead_m: float = 0.3, diameter_m: float = 0.12, tail_m: float = 0.3) -> np.ndarray:
    """A straight lead, one loop (a single crossing), a straight tail; flat on the table."""
    r = 0.0025
    loop = curves.curl(diameter_m, r)
    t_in = loop[1] - loop[0]
    t_in /= np.linalg.norm(t_in)
    t_out = loop[-1] - loop[-2]
    t_out /= np.linalg.norm(t_out)
    lead = np.linspace(loop[0] - lead_m * t_in, loop[0], 80)
    tail = np.linspace(loop[-1], loop[-1] + tail_m * t_out, 80)
    pts = curves.rotate_z(curves.concat(lead, loop, tail), 1.2)  # the long way across the frame
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    return pts - np.array([centre[0] - 0.45, centre[1] - 0.05, 0.0])


def frame_of(renderer: Renderer, points: np.ndarray):
    cap = renderer.render_cable(points)
    return to_frame(cap, labels.scene_labels(points, analyze(points), cap, renderer.cable)), cap
