"""The PhoXi driver against the fake harvester: units, crop and intrinsics, base frame, late frames, faults."""

import json

import numpy as np
import pytest

from server.core.camera import CameraModel
from server.robot.faults import CameraFault
from server.robot.phoxi.calibration import CalibrationError, CameraCalibration
from server.robot.phoxi.camera import PhoXiCamera, PhoXiConfig
from server.robot.phoxi.fake import FakeHarvester, plane_scene
from server.robot.phoxi.genicam import HarvestersBackend
from server.robot.protocols import DepthCamera

W, H, F = 64, 48, 60.0
T_BASE_CAMERA = np.array([[0.0, -1.0, 0.0, 0.45], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.25], [0, 0, 0, 1]])


def _calibration(crop=None) -> CameraCalibration:
    return CameraCalibration.from_dict(
        {
            "T_base_camera": T_BASE_CAMERA.tolist(),
            "intrinsics": {"fx": F, "fy": F, "cx": W / 2, "cy": H / 2},
            "image_shape": [H, W],
            "distortion": [0, 0, 0, 0, 0],
            "date": "2026-12-01",
            "crop": crop,
        }
    )


async def _camera(harvester: FakeHarvester, crop=None, timeout_s: float = 2.0) -> PhoXiCamera:
    cam = PhoXiCamera(
        HarvestersBackend("/opt/producer.cti", "PHOXI-FAKE-1", lambda: harvester),
        _calibration(crop),
        PhoXiConfig(fetch_timeout_s=timeout_s),
    )
    await cam.connect()
    return cam


async def test_a_frame_in_metres_in_the_base_frame_with_invalid_pixels_zero():
    harvester = FakeHarvester(plane_scene(W, H, 1200.0, F))
    cam = await _camera(harvester)
    assert isinstance(cam, DepthCamera)
    nm = harvester.acquirer.remote_device.node_map
    assert (nm.TriggerMode.value, nm.TriggerSource.value) == ("On", "Software")
    obs = await cam.capture()
    assert obs.depth.shape == (H, W) and obs.depth.dtype == np.float32
    assert obs.depth[0, 0] == 0.0 and (obs.points[0, 0] == 0).all()  # the dropped-out pixel
    assert obs.depth[10, 10] == pytest.approx(1.2)
    np.testing.assert_allclose(obs.points[1:, 1:, 2], 1.25 - 1.2, atol=1e-5)  # the table plane, base frame
    # pixels and points agree through the posed camera model perception uses
    uv, z = CameraModel.posed(obs.intrinsics, obs.T_base_camera).project(obs.points[20, 30])
    np.testing.assert_allclose(uv, (30, 20), atol=1e-3)
    assert z == pytest.approx(1.2)
    assert obs.intensity.dtype == np.uint8 and obs.intensity[H // 2, 5] > obs.intensity[5, 5]  # the bright cable
    await cam.close()


async def test_the_crop_moves_the_principal_point_and_keeps_points_consistent():
    cam = await _camera(FakeHarvester(plane_scene(W, H, 1200.0, F)), crop=[8, 4, 40, 32])
    obs = await cam.capture()
    assert obs.depth.shape == (32, 40)
    assert (obs.intrinsics.cx, obs.intrinsics.cy) == (W / 2 - 8, H / 2 - 4)
    uv, _ = CameraModel.posed(obs.intrinsics, obs.T_base_camera).project(obs.points[10, 12])
    np.testing.assert_allclose(uv, (12, 10), atol=1e-3)
    await cam.close()


async def test_a_late_frame_of_a_timed_out_capture_is_discarded():
    harvester = FakeHarvester(plane_scene(W, H), latency_s=0.3)
    cam = await _camera(harvester, timeout_s=0.1)
    with pytest.raises(CameraFault, match="no frame within"):
        await cam.capture()
    harvester.wait_delivered(1)  # frame 1 arrives late
    harvester.acquirer.latency_s = 0.0
    obs = await cam.capture()
    assert obs.frame_id == 2 and cam.backend.discarded == 1  # dropped before the new exposure
    await cam.close()


async def test_no_device_and_missing_extra_are_camera_faults():
    empty = FakeHarvester()
    empty.serial = "OTHER"
    cam = PhoXiCamera(HarvestersBackend("/opt/producer.cti", "PHOXI-FAKE-1", lambda: empty), _calibration())
    with pytest.raises(CameraFault, match="no device matches"):
        await cam.connect()
    real = PhoXiCamera(HarvestersBackend("/nonexistent.cti"), _calibration())
    with pytest.raises(CameraFault):  # harvesters is an optional extra: absent here, or no such producer
        await real.connect()


def test_calibration_files_are_checked_field_by_field(tmp_path):
    good = _calibration().to_dict()
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(good))
    assert CameraCalibration.load(path).intrinsics.width == W
    with pytest.raises(CalibrationError, match="missing field 'date'"):
        CameraCalibration.from_dict({k: v for k, v in good.items() if k != "date"})
    with pytest.raises(CalibrationError, match="rigid transform"):
        CameraCalibration.from_dict(good | {"T_base_camera": np.eye(3).tolist()})
    with pytest.raises(CalibrationError, match="not a rotation"):
        CameraCalibration.from_dict(good | {"T_base_camera": (np.diag([2.0, 1, 1, 1])).tolist()})
    with pytest.raises(CalibrationError, match="outside"):
        CameraCalibration.from_dict(good | {"crop": [60, 0, 10, 10]})
    path.write_text("{")
    with pytest.raises(CalibrationError, match="not JSON"):
        CameraCalibration.load(path)
    with pytest.raises(CalibrationError, match="No such file"):
        CameraCalibration.load(tmp_path / "missing.json")
