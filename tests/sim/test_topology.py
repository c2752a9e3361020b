"""Knot topology ground truth: the cases of issue #2 §3 and the paper's knot intervals K(c)."""

import numpy as np
import pytest

from server.sim import curves, topology
from server.sim.cable import resample_polyline


def with_tails(core: np.ndarray, tail_m: float = 0.4) -> np.ndarray:
    """A knot core with straight tails leaving its two exits (the core's exits both point toward +y)."""
    up = np.array([0.0, 0.05, 0.0])
    start = np.linspace(core[0] + up + [tail_m, 0, 0], core[0] + up, 20)
    end = np.linspace(core[-1] + up, core[-1] + up - [tail_m, 0, 0], 20)
    return curves.concat(start, np.vstack([core[0] + up * 0.5, core, core[-1] + up * 0.5]), end)


def overhand(diameter: float = 0.13) -> np.ndarray:
    return with_tails(curves.knot_core("overhand", diameter, 0.0025))


def figure_eight(diameter: float = 0.13) -> np.ndarray:
    return with_tails(curves.knot_core("figure8", diameter, 0.0025))


def flip_one_crossing(points: np.ndarray) -> np.ndarray:
    """The same diagram with one crossing changed: lift the under strand of the first crossing above the over."""
    p = resample_polyline(points, 600)
    view = np.array([0.0, 0.0, 1.0])
    e1, e2 = topology._frame(view)
    xy = np.ascontiguousarray(np.stack([p @ e1, p @ e2], 1))
    h = np.ascontiguousarray(p @ view)
    pa, pb, over, _ = topology._crossings(xy, h, False)
    k = 0
    under = pb[k] if over[k] else pa[k]
    top = max(h[int(pa[k])], h[int(pb[k])])
    idx = np.arange(len(p))
    bump = np.exp(-0.5 * ((idx - under) / 3.0) ** 2)
    q = p.copy()
    q[:, 2] += bump * (top - h[int(under)] + 0.01)
    return q


@pytest.mark.parametrize(
    ("make", "expected", "det", "omega"),
    [(overhand, "3_1", 3, 2.0), (figure_eight, "4_1", 5, 4.0)],
)
def test_parametric_knots_with_tails_read_as_their_type(make, expected, det, omega):
    topo = topology.analyze(make())
    assert topo.knot_type == expected
    assert topo.determinant == det
    assert topo.alexander_omega == pytest.approx(omega)
    assert topo.n_knots == 1
    a, b, t = topo.intervals[0]
    assert t == expected
    assert 0.0 < a < b < 1.0


@pytest.mark.parametrize("make", [overhand, figure_eight])
def test_changing_one_crossing_unties_the_diagram(make):
    topo = topology.analyze(flip_one_crossing(make()))
    assert topo.knot_type == "0_1"
    assert topo.untangled and topo.intervals == ()


def test_coils_and_twisted_loops_are_unknots():
    th = np.linspace(0, 8 * np.pi, 400)
    coil = np.stack([0.05 * np.cos(th), 0.05 * np.sin(th), 0.004 * th], 1)  # a helix: 4 stacked loops
    assert topology.knot_type(coil) == "0_1"
    flat_coil = coil * np.array([1, 1, 0.2])
    assert topology.knot_type(flat_coil) == "0_1"
    loop = curves.curl(0.12, 0.0025)
    assert topology.crossing_count(loop, [0, 0, 1]) == 1
    assert topology.knot_type(loop) == "0_1"
    # A loop whose strand twists about itself: a small helix wound around the cable's path.
    s = np.linspace(0, 1, 500)
    base = resample_polyline(np.vstack([[-0.3, 0, 0], curves.curl(0.12, 0.0025), [0.6, 0.1, 0.0]]), 500)
    twist = 0.004 * np.stack([np.zeros_like(s), np.cos(60 * np.pi * s), np.sin(60 * np.pi * s)], 1)
    assert topology.knot_type(base + twist) == "0_1"


def test_two_knots_in_series_give_two_intervals_in_order():
    a = curves.knot_core("overhand", 0.12, 0.0025)
    b = curves.knot_core("figure8", 0.12, 0.0025)
    up = np.array([0.0, 0.05, 0.0])
    # overhand exits at (±x, top); lead the end exit sideways to the figure-eight's start exit, far along -x.
    shift = np.array([-0.5, 0.0, 0.0])
    b = b + shift
    bridge = np.linspace(a[-1] + up, b[0] + up, 30)
    lead_in = np.linspace(a[0] + up + [0.4, 0, 0], a[0] + up, 20)
    lead_out = np.linspace(b[-1] + up, b[-1] + up - [0.4, 0, 0], 20)
    cable = curves.concat(lead_in, a, bridge, b, lead_out)
    topo = topology.analyze(cable)
    assert topo.knot_type == "3_1#4_1"
    assert topo.determinant == 15
    assert topo.alexander_omega == pytest.approx(8.0)
    assert [t for _, _, t in topo.intervals] == ["3_1", "4_1"]
    (a1, b1, _), (a2, b2, _) = topo.intervals
    assert a1 < b1 <= a2 < b2


def test_cinquefoil_reads_as_5_1():
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    p, q = 2, 5  # the (2, 5) torus knot
    knot = np.stack([(2 + np.cos(q * th)) * np.cos(p * th), (2 + np.cos(q * th)) * np.sin(p * th), -np.sin(q * th)], 1)
    # Cut open on the outside and add tails.
    i = int(np.argmax(knot[:, 0]))
    arc = np.roll(knot, -i, axis=0)[3:-3]
    open_curve = np.vstack([arc[0] + [4, 0, 0], arc, arc[-1] + [4, 0, 0]])
    topo = topology.analyze(open_curve)
    assert topo.knot_type == "5_1"
    assert (topo.determinant, topo.alexander_omega) == (5, pytest.approx(1.0))


def test_result_does_not_depend_on_units_or_vertex_count():
    base = overhand()
    for scale, n in ((1.0, 151), (1000.0, 201), (0.01, 90)):
        assert topology.knot_type(resample_polyline(base * scale, n)) == "3_1"


def test_invalid_curves_are_rejected_with_a_message():
    with pytest.raises(ValueError, match="at least 4"):
        topology.validate_curve(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        topology.validate_curve(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 0, 0], [3, 0, 0]]))
    with pytest.raises(ValueError, match="N x 3"):
        topology.validate_curve(np.zeros((10, 2)))
