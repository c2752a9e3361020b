"""``sgtm doctor`` against the fake controller and the fake PhoXi: it passes on a ready rig and names each problem."""

import json

import numpy as np
import pytest

from server.robot.doctor import run_checks
from server.robot.lab_config import LabConfig
from server.robot.loopback import serve
from server.robot.phoxi.fake import FakeHarvester, plane_scene
from server.robot.yumi.fake_rws import FakeRwsController, RapidServerEmulator
from server.robot.yumi.mailbox import RapidMailbox
from server.robot.yumi.rws import RwsClient, RwsConfig

W, H, F = 64, 48, 60.0


def _calibration(path, height_m: float = 1.2, **over) -> None:
    """The fake PhoXi looks straight down at a plane 1.2 m away: at this height the plane is the table z = 0."""
    cal = {
        "T_base_camera": [[0, -1, 0, 0.45], [-1, 0, 0, 0], [0, 0, -1, height_m], [0, 0, 0, 1]],
        "intrinsics": {"fx": F, "fy": F, "cx": W / 2, "cy": H / 2},
        "image_shape": [H, W],
        "date": "2026-12-01",
    } | over
    path.write_text(json.dumps(cal))


def _config(tmp_path, url: str, box_x=(0.15, 0.55), password="robotics", camera_height_m=1.2) -> LabConfig:
    host, port = url.removeprefix("http://").split(":")
    _calibration(tmp_path / "cal.json", camera_height_m)
    return LabConfig.from_dict(
        {
            "yumi": {"host": host, "port": int(port), "password": password},
            "phoxi": {"device_id": "PHOXI-FAKE-1", "gentl_producer": "/opt/producer.cti"},
            "calibration": {"file": "cal.json"},
            "safety": {"workspace_x_m": list(box_x), "workspace_y_m": [-0.4, 0.4]},
        },
        base=tmp_path,
    )


@pytest.fixture
async def ready():
    controller = FakeRwsController()
    controller.state.signals.update({"hand_StatusCalibrated_L": "1", "hand_StatusCalibrated_R": "1"})
    RapidServerEmulator(controller, time_scale=0.0)
    async with serve(controller.app) as url:
        async with RwsClient(RwsConfig(base_url=url)) as rws:
            await RapidMailbox(rws).install()
        yield controller, url


def _by_name(checks) -> dict:
    return {c.name: c for c in checks}


async def test_a_ready_rig_passes_every_check(tmp_path, ready):
    _, url = ready
    checks = await run_checks(_config(tmp_path, url), lambda: FakeHarvester(plane_scene(W, H, 1200.0, F)))
    assert [c.name for c in checks] == [
        "controller",
        "auth",
        "robotware",
        "opmode and motors",
        "RAPID and command server",
        "gripper calibration",
        "calibration file",
        "camera frame",
        "table plane",
        "workspace box",
    ]
    assert all(c.ok for c in checks), [c.line() for c in checks if not c.ok]
    assert "64 x 48" in _by_name(checks)["camera frame"].detail
    assert "0.0 mm at (0.35, 0.00) m" in _by_name(checks)["table plane"].detail


async def test_a_calibration_that_puts_the_table_off_z0_fails_the_table_check(tmp_path, ready):
    _, url = ready
    cfg = _config(tmp_path, url, camera_height_m=1.23)
    checks = _by_name(await run_checks(cfg, lambda: FakeHarvester(plane_scene(W, H, 1200.0, F))))
    table = checks["table plane"]
    assert not table.ok and "+30.0 mm" in table.detail and "calibration" in table.fix


async def test_each_problem_is_named_with_its_fix(tmp_path, ready):
    controller, url = ready
    controller.state.opmode = "MANR"
    controller.state.signals["hand_StatusCalibrated_R"] = "0"
    controller.state.symbols[("T_ROB_L", "SGTM_Server", "server_version")] = "0"
    harvester = FakeHarvester()
    harvester.serial = "SOMEONE-ELSE"
    checks = _by_name(await run_checks(_config(tmp_path, url, box_x=(0.7, 0.95)), lambda: harvester))
    assert not checks["opmode and motors"].ok and "AUTO" in checks["opmode and motors"].fix
    assert not checks["RAPID and command server"].ok and "T_ROB_L v0" in checks["RAPID and command server"].detail
    assert not checks["gripper calibration"].ok and "right not calibrated" in checks["gripper calibration"].detail
    assert not checks["camera frame"].ok and "no device matches" in checks["camera frame"].detail
    assert not checks["workspace box"].ok and "shrink" in checks["workspace box"].fix
    assert checks["auth"].ok


async def test_wrong_credentials_and_no_controller(tmp_path, ready):
    _, url = ready
    checks = _by_name(await run_checks(_config(tmp_path, url, password="wrong")))
    assert not checks["auth"].ok and "password" in checks["auth"].fix
    assert "opmode and motors" not in checks  # nothing more can be asked without a session
    port = int(url.rsplit(":", 1)[1])
    gone = _config(tmp_path, f"http://127.0.0.1:{port + 1 if port < 65535 else port - 1}")
    checks = _by_name(await run_checks(gone))
    assert not checks["controller"].ok and "host and port" in checks["controller"].fix
    assert not checks["camera frame"].ok  # harvesters is not installed here, or no producer: named either way
    np.testing.assert_equal(checks["calibration file"].ok, True)
