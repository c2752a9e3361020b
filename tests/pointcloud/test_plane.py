"""The table plane by RANSAC, with both engines, on clouds whose plane is known."""

import numpy as np
import pytest

from server.pointcloud import CloudConfig, Engine, fit_plane


def _tilted_table(n=40_000, tilt_deg=3.0, height=0.02, seed=0, clutter=0.3):
    """A table tilted about y by ``tilt_deg`` at ``height`` above the origin, with a share of points above it
    (the cable, the grippers) that RANSAC must ignore."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.3, -0.5], [0.9, 0.5], size=(n, 2))
    z = height + np.tan(np.radians(tilt_deg)) * xy[:, 0] + rng.normal(0, 0.0005, n)
    above = rng.random(n) < clutter
    z[above] += rng.uniform(0.01, 0.4, above.sum())
    return np.column_stack([xy, z])


@pytest.mark.parametrize("engine", list(Engine))
def test_a_tilted_table_is_found_under_clutter(engine):
    plane = fit_plane(_tilted_table(), CloudConfig(plane_engine=engine))
    assert plane.tilt_deg == pytest.approx(3.0, abs=0.05)
    assert plane.height_at(0.0, 0.0) == pytest.approx(0.02, abs=0.001)
    assert plane.normal[2] > 0  # oriented up, whichever way the hypothesis pointed
    assert plane.inlier_fraction == pytest.approx(0.7, abs=0.03)
    assert plane.rms_m < 0.001


def test_an_organized_cloud_skips_its_invalid_zero_points():
    p = _tilted_table(n=4800, tilt_deg=0.0, clutter=0.0).reshape(48, 100, 3)
    p[:10] = 0.0  # invalid rows: all-zero points
    plane = fit_plane(p)
    assert plane.inlier_fraction > 0.99 and plane.height_at(0.3, 0.1) == pytest.approx(0.02, abs=0.001)
    np.testing.assert_allclose(plane.distance(np.array([[0.0, 0.0, 0.05]])), [0.03], atol=0.001)


def test_too_few_points_or_bad_settings_are_refused():
    with pytest.raises(ValueError, match="at least 3 points"):
        fit_plane(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="collinear"):
        fit_plane(np.column_stack([np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)]))
    with pytest.raises(ValueError, match="positive"):
        CloudConfig(plane_threshold_m=0.0)
