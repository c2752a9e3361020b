"""The pinhole camera model: projection and what lies in its view."""

import numpy as np

from server.core import CameraModel, Intrinsics

# 1 m above the table, looking straight down (image u along -y, v along -x, as the simulator's overhead camera).
T = np.array([[0.0, -1.0, 0.0, 0.45], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
CAM = CameraModel.posed(Intrinsics(500.0, 500.0, 319.5, 239.5, 640, 480), T)


def test_a_point_below_the_centre_projects_to_the_principal_point_at_its_range():
    (u, v), z = CAM.project(np.array([0.45, 0.0, 0.0]))
    assert (u, v, z) == (319.5, 239.5, 1.0)


def test_in_view_keeps_the_margin_in_metres_at_the_points_range():
    # 320 px either side of the centre at fx = 500 px: the edges lie at y = +-0.64 m, 1 m away.
    assert CAM.in_view(np.array([0.45, 0.6, 0.0]))
    assert not CAM.in_view(np.array([0.45, 0.6, 0.0]), margin_m=0.05)
    assert CAM.in_view(np.array([0.45, 0.55, 0.0]), margin_m=0.05)
    assert not CAM.in_view(np.array([0.45, 0.7, 0.0]))
    # Nearer the camera the same offset leaves the image: 0.5 m away the edge is at y = 0.32 m.
    assert not CAM.in_view(np.array([0.45, 0.55, 0.5]))


def test_nothing_behind_the_camera_is_in_view():
    assert not CAM.in_view(np.array([0.45, 0.0, 1.5]))
