"""The PhoXi through Photoneo's own Python API (``phoxi-api``, which needs PhoXi Control running on the host).

An optional extra, imported only when this backend connects. The device's frame settings are narrowed to the
point cloud and the texture; the software trigger returns the frame id that ``fetch`` then asks for.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from server.robot.faults import CameraFault
from server.robot.phoxi.backend import BackendTimeout, RawFrame

OUTPUTS = ("PointCloud", "Texture")


def _control() -> Any:
    try:
        from phoxi_api import PhoXiControl
    except ImportError as e:
        raise CameraFault("the phoxi-api PhoXi backend needs Photoneo's package: pip install phoxi-api") from e
    return PhoXiControl()


class PhoXiApiBackend:
    """``PhoXiBackend`` on the device ``device_id`` as PhoXi Control lists it."""

    def __init__(self, device_id: str, control_factory: Callable[[], Any] | None = None) -> None:
        self.device_id = device_id
        self._factory = control_factory or _control
        self._device: Any = None
        self._wanted = -1

    def connect(self) -> None:
        control = self._factory()
        if not control.is_phoxicontrol_running():
            raise CameraFault("PhoXi Control is not running on this host: start it before the camera connects")
        self._device = control.connect(self.device_id)

    def configure(self) -> None:
        d = self._device
        settings = d.frame_settings()
        outputs = dict(settings.value)
        settings.value = {k: k in OUTPUTS for k in outputs}
        d.set_trigger_mode(type(d).TriggerMode.SOFTWARE)
        d.start_acquisition()

    def trigger(self) -> int:
        self._wanted = int(self._device.trigger_frame(True, False))
        return self._wanted

    def fetch(self, timeout_s: float) -> RawFrame:
        try:
            frame = self._device.get_frame(self._wanted, timeout_ms=max(1, int(timeout_s * 1000)))
        except Exception as e:
            if "timeout" in type(e).__name__.lower():
                raise BackendTimeout() from e
            raise
        if frame.Successful is False or frame.Texture is None or frame.PointCloud is None:
            raise CameraFault(f"PhoXi frame {self._wanted} was not grabbed: {frame.Messages or 'no message'}")
        return RawFrame(
            intensity=np.asarray(frame.Texture, dtype=np.float32),
            xyz_mm=np.asarray(frame.PointCloud, dtype=np.float32),
            depth_mm=None,
            frame_id=self._wanted,
            timestamp_s=time.monotonic(),
        )

    def close(self) -> None:
        if self._device is not None:
            self._device.disconnect(False, True)
            self._device = None
