"""Flying-pixel removal and voxel downsampling, with both engines."""

import numpy as np
import pytest

from server.bench.pointcloud import add_flying_pixels
from server.pointcloud import CloudConfig, Engine, outlier_mask, voxel_downsample

H, W, F, Z = 120, 160, 200.0, 1.2


def _organized_scene():
    """A camera 1.2 m above a table looking down, with a 6-pixel-wide cable hanging 0.4 m above the table: the
    rim of a thin raised object is the case a pixel-window filter must not erode."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    z_cam = np.full((H, W), Z)
    cable = (u >= 77) & (u < 83)
    z_cam[cable] = Z - 0.4
    pts = np.stack([(u - W / 2) * z_cam / F, (v - H / 2) * z_cam / F, Z - z_cam], axis=-1)
    valid = np.ones((H, W), dtype=bool)
    valid[0, :5] = False
    pts[~valid] = 0.0
    return pts.astype(np.float32), valid


@pytest.mark.parametrize("engine", list(Engine))
def test_flying_pixels_are_found_and_the_cable_rim_is_kept(engine):
    pts, valid = _organized_scene()
    noisy, moved = add_flying_pixels(pts, valid, np.array([0.0, 0.0, Z]), 150, seed=1)
    mask = outlier_mask(noisy, valid, CloudConfig(outlier_engine=engine))
    assert not (mask & ~valid).any()  # only valid pixels are ever flagged
    far = np.linalg.norm(noisy - pts, axis=-1) > 0.05  # 2 cm at 6 mm pixel spacing is near the statistic's band
    assert (mask & far).sum() == far.sum()
    assert (mask & moved).sum() >= 0.9 * moved.sum()
    assert (mask & ~moved).sum() <= 0.01 * valid.sum()
    rim = np.zeros_like(valid)
    rim[:, [77, 82]] = True
    assert (mask & rim & ~moved).sum() <= 0.05 * rim.sum()


def test_an_isolated_valid_pixel_is_an_outlier_and_shapes_are_checked():
    pts, valid = _organized_scene()
    lone = np.zeros_like(valid)
    lone[60, 20] = True
    assert outlier_mask(pts, lone)[60, 20]
    with pytest.raises(ValueError, match="H x W x 3"):
        outlier_mask(pts[..., :2], valid)
    with pytest.raises(ValueError, match="grid_neighbours"):
        CloudConfig(grid_radius_px=1, grid_neighbours=9)


@pytest.mark.parametrize("engine", list(Engine))
def test_voxels_average_their_points_and_colours(engine):
    cfg = CloudConfig(voxel_m=0.01, voxel_engine=engine)
    # two pairs, each inside one 1 cm cell of both grids (open3d starts its grid half a voxel below the points)
    pts = np.array([[0.001, 0.001, 0.001], [0.003, 0.003, 0.003], [0.052, 0.052, 0.052], [0.054, 0.054, 0.054]])
    cols = np.array([[0, 0, 0], [200, 100, 50], [10, 10, 10], [30, 30, 30]], dtype=np.uint8)
    down, c = voxel_downsample(pts, cols, cfg)
    order = np.argsort(down[:, 0])
    np.testing.assert_allclose(down[order], [[0.002, 0.002, 0.002], [0.053, 0.053, 0.053]], atol=1e-6)
    np.testing.assert_array_equal(c[order], [[100, 50, 25], [20, 20, 20]])


def test_the_engines_agree_on_a_frame_and_empty_clouds_pass_through():
    pts, valid = _organized_scene()
    flat = pts[valid]
    counts = [len(voxel_downsample(flat, None, CloudConfig(voxel_engine=e))[0]) for e in Engine]
    assert abs(counts[0] - counts[1]) <= 0.05 * counts[0]  # the grids' origins differ by under a voxel
    down, c = voxel_downsample(np.zeros((0, 3)), np.zeros((0, 3), np.uint8))
    assert down.shape == (0, 3) and c is not None and c.shape == (0, 3)
    with pytest.raises(ValueError, match="colours"):
        voxel_downsample(flat, np.zeros((3, 3), np.uint8))
