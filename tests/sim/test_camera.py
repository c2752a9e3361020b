"""The overhead camera model: pose, intrinsics, crop, and projection round trips."""

import numpy as np
import pytest

from server.sim.camera import Camera, CameraConfig


def test_default_camera_looks_down_from_1_2_m_with_the_robot_at_the_bottom():
    cam = Camera()
    assert cam.shape == (772, 1032)
    assert cam.T_base_camera[:3, 3] == pytest.approx([0.45, 0.0, 1.2])
    assert cam.rotation[:, 2] == pytest.approx([0, 0, -1])  # optical axis points down
    assert np.linalg.det(cam.rotation) == pytest.approx(1.0)
    uv, z = cam.project(np.array([[0.45, 0.0, 0.0], [0.2, 0.0, 0.0], [0.45, -0.3, 0.0]]))
    assert uv[0] == pytest.approx([515.5, 385.5])
    assert z[0] == pytest.approx(1.2)
    assert uv[1, 1] > uv[0, 1]  # nearer the robot (smaller x) is lower in the image
    assert uv[2, 0] > uv[0, 0]  # the robot's right (-y) is to the right of the image


def test_projection_and_deprojection_invert_each_other_and_match_the_rays():
    cam = Camera(CameraConfig(yaw_rad=0.3))
    pts = np.random.default_rng(0).uniform([0.1, -0.5, 0.0], [0.8, 0.5, 0.4], size=(50, 3))
    uv, z = cam.project(pts)
    assert cam.deproject(uv, z) == pytest.approx(pts, abs=1e-9)
    u, v = 100, 600
    ray = cam.rays[v, u]
    assert cam.project(cam.origin + 0.9 * ray)[0] == pytest.approx([u, v])


def test_crop_shifts_the_principal_point_and_keeps_geometry():
    full = Camera()
    crop = Camera(CameraConfig(crop=(20, 100, 700, 800)))
    assert crop.shape == (700, 800)
    p = np.array([0.5, 0.1, 0.02])
    assert crop.project(p)[0] == pytest.approx(full.project(p)[0] - [100, 20])
    with pytest.raises(ValueError, match="does not fit"):
        CameraConfig(crop=(0, 0, 800, 1032))
