"""The phoxi-api backend against a stand-in with that package's calls: settings, software trigger, timeouts."""

from enum import StrEnum

import numpy as np
import pytest

from server.robot.faults import CameraFault
from server.robot.phoxi.backend import BackendTimeout
from server.robot.phoxi.phoxi_api import PhoXiApiBackend


class PhoXiTimeoutError(Exception):
    """The name phoxi-api gives its timeout (the backend matches on it)."""


class _Settings:
    def __init__(self) -> None:
        self.value = {"PointCloud": True, "Texture": True, "NormalMap": True, "DepthMap": True}


class _Frame:
    def __init__(self, ok: bool = True) -> None:
        self.Successful = ok
        self.Messages = [] if ok else [{"text": "projector overheated"}]
        self.Texture = np.full((4, 6), 300.0, np.float32)
        self.PointCloud = np.zeros((4, 6, 3), np.float32)


class _Device:
    class TriggerMode(StrEnum):
        SOFTWARE = "Software"

    def __init__(self) -> None:
        self.settings = _Settings()
        self.mode = None
        self.acquiring = False
        self.next_id = 0
        self.ready: dict[int, _Frame] = {}
        self.disconnected = False

    def frame_settings(self) -> _Settings:
        return self.settings

    def set_trigger_mode(self, mode) -> None:
        self.mode = mode

    def start_acquisition(self) -> None:
        self.acquiring = True

    def trigger_frame(self, wait_accept=True, wait_grabbing_end=False) -> int:
        self.next_id += 1
        self.ready[self.next_id] = _Frame()
        return self.next_id

    def get_frame(self, frame_id=None, timeout_ms=10000) -> _Frame:
        if frame_id not in self.ready:
            raise PhoXiTimeoutError(f"no frame {frame_id} within {timeout_ms} ms")
        return self.ready.pop(frame_id)

    def disconnect(self, logout=False, stop_acquisition=True) -> None:
        self.disconnected = True


class _Control:
    def __init__(self, running: bool = True) -> None:
        self.running = running
        self.device = _Device()

    def is_phoxicontrol_running(self) -> bool:
        return self.running

    def connect(self, device_id: str) -> _Device:
        return self.device


def test_the_device_is_narrowed_to_cloud_and_texture_and_triggered_in_software():
    control = _Control()
    backend = PhoXiApiBackend("2019-09-051-LC3", lambda: control)
    backend.connect()
    backend.configure()
    d = control.device
    assert d.settings.value == {"PointCloud": True, "Texture": True, "NormalMap": False, "DepthMap": False}
    assert d.mode is _Device.TriggerMode.SOFTWARE and d.acquiring
    wanted = backend.trigger()
    raw = backend.fetch(1.0)
    assert raw.frame_id == wanted == 1 and raw.shape == (4, 6) and raw.xyz_mm.shape == (4, 6, 3)
    with pytest.raises(BackendTimeout):
        backend.fetch(0.01)  # frame 1 was consumed; nothing new was triggered
    d.ready[backend.trigger()] = _Frame(ok=False)
    with pytest.raises(CameraFault, match="projector overheated"):
        backend.fetch(1.0)
    backend.close()
    assert d.disconnected


def test_phoxi_control_not_running_or_absent_is_a_camera_fault():
    with pytest.raises(CameraFault, match="PhoXi Control is not running"):
        PhoXiApiBackend("X", lambda: _Control(running=False)).connect()
    with pytest.raises(CameraFault):  # the optional package is not installed here
        PhoXiApiBackend("X").connect()
