"""The lab config (TOML): every field parsed into the drivers' configs, every mistake named by section and key."""

import pytest

from server.core import Arm
from server.robot.lab_config import LabConfig, LabConfigError

GOOD = """
[yumi]
host = "10.0.0.5"
port = 8080
user = "Lab User"
password_env = "TEST_YUMI_PASSWORD"

[phoxi]
backend = "genicam"
device_id = "2019-09-051-LC3"
gentl_producer = "/opt/producer.cti"

[calibration]
file = "cal.json"

[safety]
workspace_x_m = [0.15, 0.55]
workspace_y_m = [-0.4, 0.4]
workspace_z_m = [0.03, 0.7]
max_speed_mps = 0.4
max_grip_force_n = 15
"""


def test_a_full_config_reaches_the_drivers(tmp_path, monkeypatch):
    monkeypatch.setenv("TEST_YUMI_PASSWORD", "s3cret")
    path = tmp_path / "lab.toml"
    path.write_text(GOOD)
    cfg = LabConfig.load(path)
    assert cfg.yumi.rws.base_url == "http://10.0.0.5:8080"
    assert (cfg.yumi.rws.user, cfg.yumi.rws.password) == ("Lab User", "s3cret")
    assert cfg.yumi.safety.boxes[Arm.RIGHT].x_m == (0.15, 0.55)
    assert cfg.yumi.safety.max_speed_mps == 0.4 and cfg.yumi.safety.max_grip_force_n == 15.0
    assert cfg.phoxi.device_id == "2019-09-051-LC3"
    assert cfg.calibration_file == tmp_path / "cal.json"  # relative to the config file


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace('host = "10.0.0.5"\n', ""), r"\[yumi\] host is missing"),
        (lambda t: t.replace("port = 8080", 'port = "eighty"'), r"\[yumi\] port must be a int"),
        (lambda t: t.replace("TEST_YUMI_PASSWORD", "UNSET_VARIABLE_X"), "UNSET_VARIABLE_X is not set"),
        (lambda t: t.replace("[0.15, 0.55]", "[0.55, 0.15]"), r"workspace_x_m must be \[low, high\]"),
        (lambda t: t.replace("max_speed_mps = 0.4", "max_speed_mps = 3"), "max_speed_mps"),
        (lambda t: t.replace("max_grip_force_n = 15", "max_grip_force_n = 40"), "max_grip_force_n"),
        (lambda t: t.replace('backend = "genicam"', 'backend = "usb"'), r"\[phoxi\] backend 'usb'"),
        (
            lambda t: t.replace('backend = "genicam"', 'backend = "phoxi-api"').replace(
                'device_id = "2019-09-051-LC3"\n', ""
            ),
            r"\[phoxi\] device_id",
        ),
        (lambda t: t.replace('file = "cal.json"', ""), r"\[calibration\] file is missing"),
        (lambda t: t + "\n[[yumi]]\n", "not TOML"),
    ],
)
def test_mistakes_are_named(tmp_path, monkeypatch, edit, message):
    monkeypatch.setenv("TEST_YUMI_PASSWORD", "s3cret")
    path = tmp_path / "lab.toml"
    path.write_text(edit(GOOD))
    with pytest.raises(LabConfigError, match=message):
        LabConfig.load(path)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(LabConfigError, match="No such file"):
        LabConfig.load(tmp_path / "nope.toml")
