"""A fake PhoXi at the backend boundary: it duck-types harvesters' ``Harvester`` and ``ImageAcquirer`` (node map,
software trigger, payload components in ``ComponentIDValue`` order, timeouts) around a frame source."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# Photoneo's component ids, in the order a PhoXi lists them
COMPONENT_IDS = {"Intensity": 1, "Range": 2, "Normal": 3, "Confidence": 4, "Event": 5, "ColorCamera": 6}
FrameSource = Callable[[], tuple[np.ndarray, np.ndarray]]  # -> (texture H x W, xyz mm H x W x 3)


class FakeTimeoutException(Exception):
    """Stands in for genicam's TimeoutException (the backend matches on the name)."""


def plane_scene(width: int = 64, height: int = 48, distance_mm: float = 1200.0, f_px: float = 60.0) -> FrameSource:
    """A table plane facing the camera with a bright cable stripe across it and one dropped-out pixel."""

    def frame() -> tuple[np.ndarray, np.ndarray]:
        v, u = np.mgrid[0:height, 0:width].astype(np.float32)
        z = np.full((height, width), distance_mm, dtype=np.float32)
        xyz = np.stack([(u - width / 2) * z / f_px, (v - height / 2) * z / f_px, z], axis=-1)
        tex = np.full((height, width), 200.0, dtype=np.float32)
        tex[height // 2 - 2 : height // 2 + 2] = 900.0
        xyz[0, 0] = 0.0  # no measurement
        return tex, xyz

    return frame


@dataclass
class _Node:
    value: Any = None
    on_execute: Callable[[], None] | None = None
    symbolics: list[str] = field(default_factory=list)

    def execute(self) -> None:
        if self.on_execute is not None:
            self.on_execute()


class _NodeMap:
    def __init__(self, acquirer: FakeImageAcquirer) -> None:
        self._acq = acquirer
        for name in ("UserSetSelector", "TriggerSelector", "TriggerMode", "TriggerSource"):
            setattr(self, name, _Node())
        self.UserSetLoad = _Node()
        self.TriggerSoftware = _Node(on_execute=acquirer.software_trigger)
        self.ComponentSelector = _Node(value="Intensity", symbolics=list(COMPONENT_IDS))
        self._enabled: dict[str, bool] = dict.fromkeys(COMPONENT_IDS, False)

        self.ComponentEnable = _SelectedEnable(self)
        self.ComponentIDValue = _SelectedId(self)


class _SelectedEnable:
    """``ComponentEnable`` of whichever component ``ComponentSelector`` selects."""

    def __init__(self, nm: _NodeMap) -> None:
        self._nm = nm

    @property
    def value(self) -> bool:
        return self._nm._enabled[self._nm.ComponentSelector.value]

    @value.setter
    def value(self, on: bool) -> None:
        self._nm._enabled[self._nm.ComponentSelector.value] = bool(on)


class _SelectedId:
    def __init__(self, nm: _NodeMap) -> None:
        self._nm = nm

    @property
    def value(self) -> int:
        return COMPONENT_IDS[self._nm.ComponentSelector.value]


@dataclass
class _Component:
    data: np.ndarray
    width: int
    height: int
    data_format: str


@dataclass
class _Payload:
    components: list[_Component]


@dataclass
class _Buffer:
    """A fetched buffer; leaving its ``with`` block queues it back, as harvesters' does."""

    payload: _Payload
    frame_id: int
    queued_back: bool = False

    def __enter__(self) -> _Buffer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.queued_back = True


class FakeImageAcquirer:
    """Frames appear ``latency_s`` after each software trigger; ``fetch`` hands them out in order."""

    def __init__(self, source: FrameSource, latency_s: float = 0.0) -> None:
        self.source = source
        self.latency_s = latency_s
        self.remote_device = type("RemoteDevice", (), {})()
        self.remote_device.node_map = _NodeMap(self)
        self.started = False
        self.triggers = 0
        self._frames: queue.Queue[_Buffer] = queue.Queue()

    def software_trigger(self) -> None:
        if not self.started or self.remote_device.node_map.TriggerMode.value != "On":
            return
        self.triggers += 1
        frame_id = self.triggers
        tex, xyz = self.source()

        def deliver() -> None:
            comps = []
            nm = self.remote_device.node_map
            for name in sorted(COMPONENT_IDS, key=COMPONENT_IDS.__getitem__):
                if not nm._enabled[name]:
                    continue
                h, w = tex.shape
                if name == "Intensity":
                    comps.append(_Component(tex.astype(np.uint16).ravel(), w, h, "Mono16"))
                elif name == "Range":
                    comps.append(_Component(xyz.astype(np.float32).ravel(), w, h, "Coord3D_ABC32f"))
                elif name == "Confidence":
                    comps.append(
                        _Component(np.where(xyz[..., 2] > 0, 255, 0).astype(np.uint8).ravel(), w, h, "Confidence8")
                    )
            self._frames.put(_Buffer(_Payload(comps), frame_id))

        if self.latency_s > 0:
            threading.Timer(self.latency_s, deliver).start()
        else:
            deliver()

    def start(self) -> None:
        self.started = True

    def stop(self) -> None:
        self.started = False

    def destroy(self) -> None:
        self.started = False

    def fetch(self, timeout: float = 0.0) -> _Buffer:
        try:
            return self._frames.get(timeout=timeout)
        except queue.Empty:
            raise FakeTimeoutException(f"no buffer within {timeout} s") from None


class FakeHarvester:
    """``Harvester`` with one fake PhoXi behind a fake GenTL producer."""

    def __init__(self, source: FrameSource | None = None, latency_s: float = 0.0, serial: str = "PHOXI-FAKE-1") -> None:
        self.acquirer = FakeImageAcquirer(source or plane_scene(), latency_s)
        self.serial = serial
        self.files: list[str] = []
        self.device_info_list: list[dict[str, str]] = []

    def add_file(self, path: str) -> None:
        self.files.append(path)

    def update(self) -> None:
        self.device_info_list = [{"serial_number": self.serial}] if self.files else []

    def create(self, search: Any = 0) -> FakeImageAcquirer:
        if isinstance(search, dict) and search.get("serial_number") != self.serial:
            raise ValueError(f"no device matches {search}")
        return self.acquirer

    def reset(self) -> None:
        self.device_info_list = []

    def wait_delivered(self, n: int, timeout_s: float = 2.0) -> None:
        end = time.monotonic() + timeout_s
        while self.acquirer._frames.qsize() < n and time.monotonic() < end:
            time.sleep(0.005)
