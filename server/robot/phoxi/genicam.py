"""The PhoXi over GigE Vision (firmware 1.13 and newer) through ``harvesters`` and a GenTL producer.

``harvesters`` is an optional extra (``sgtm[photoneo]``) and imported only when this backend connects. Components
arrive in increasing ``ComponentIDValue`` order, so the payload is mapped by enumerating the enabled ones.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from server.robot.faults import CameraFault
from server.robot.phoxi.backend import BackendTimeout, RawFrame

COMPONENTS = ("Intensity", "Range", "Confidence")


def _harvester() -> Any:
    try:
        from harvesters.core import Harvester
    except ImportError as e:
        raise CameraFault("the GenICam PhoXi backend needs harvesters: pip install 'sgtm[photoneo]'") from e
    return Harvester()


class HarvestersBackend:
    """``PhoXiBackend`` on a GenTL producer (``cti_path``) and the device with ``serial`` (the first if None)."""

    def __init__(
        self, cti_path: str, serial: str | None = None, harvester_factory: Callable[[], Any] | None = None
    ) -> None:
        self.cti_path = cti_path
        self.serial = serial
        self._factory = harvester_factory or _harvester
        self._h: Any = None
        self._ia: Any = None
        self._order: list[str] = []
        self._next_id = 0
        self.discarded = 0  # late buffers dropped before a trigger

    def connect(self) -> None:
        self._h = self._factory()
        self._h.add_file(self.cti_path)
        self._h.update()
        if not self._h.device_info_list:
            raise CameraFault(f"no GenICam device found through {self.cti_path}")
        self._ia = self._h.create({"serial_number": self.serial} if self.serial else 0)

    def configure(self) -> None:
        nm = self._ia.remote_device.node_map
        nm.UserSetSelector.value = "Default"
        nm.UserSetLoad.execute()
        nm.TriggerSelector.value = "FrameStart"
        nm.TriggerMode.value = "On"
        nm.TriggerSource.value = "Software"
        ids: dict[str, int] = {}
        for name in nm.ComponentSelector.symbolics:
            nm.ComponentSelector.value = name
            nm.ComponentEnable.value = name in COMPONENTS
            if name in COMPONENTS:
                ids[name] = int(nm.ComponentIDValue.value)
        missing = [c for c in COMPONENTS if c not in ids]
        if missing:
            raise CameraFault(f"the device offers no {', '.join(missing)} component")
        self._order = sorted(ids, key=ids.__getitem__)
        self._ia.start()

    def trigger(self) -> int:
        """Drop any buffer still queued (the late frame of a capture that timed out), then expose. Frames are
        numbered here, since a GenTL producer's own buffer ids do not count triggers."""
        while True:
            try:
                stale = self._ia.fetch(timeout=0.001)
            except Exception as e:
                if "timeout" in type(e).__name__.lower():
                    break
                raise
            with stale:
                self.discarded += 1
        self._ia.remote_device.node_map.TriggerSoftware.execute()
        self._next_id += 1
        return self._next_id

    def fetch(self, timeout_s: float) -> RawFrame:
        try:
            buffer = self._ia.fetch(timeout=timeout_s)
        except Exception as e:
            if "timeout" in type(e).__name__.lower():
                raise BackendTimeout() from e
            raise
        with buffer as b:
            parts = dict(zip(self._order, b.payload.components, strict=False))
            inten = parts["Intensity"]
            h, w = int(inten.height), int(inten.width)
            rng = parts["Range"]
            conf = parts.get("Confidence")
            return RawFrame(
                intensity=np.asarray(inten.data, dtype=np.float32).reshape(h, w).copy(),
                xyz_mm=np.asarray(rng.data, dtype=np.float32).reshape(int(rng.height), int(rng.width), 3).copy(),
                depth_mm=None,
                frame_id=self._next_id,
                timestamp_s=time.monotonic(),
                confidence=None if conf is None else np.asarray(conf.data, dtype=np.uint8).reshape(h, w).copy(),
            )

    def close(self) -> None:
        if self._ia is not None:
            self._ia.stop()
            self._ia.destroy()
            self._ia = None
        if self._h is not None:
            self._h.reset()
            self._h = None
