"""A ``PhoXiBackend`` over HTTP, for a camera served by another process: the hardware-in-the-loop simulator's
fake PhoXi (``sgtm hil serve``). ``POST /trigger`` starts an exposure; ``GET /frame?timeout=S`` returns the next
frame as an ``.npz`` (intensity, xyz_mm, frame_id), or 504 when none came in time."""

from __future__ import annotations

import io
import time

import httpx
import numpy as np

from server.robot.faults import CameraFault
from server.robot.phoxi.backend import BackendTimeout, RawFrame


def frame_bytes(raw: RawFrame) -> bytes:
    """A raw frame as the remote backend's wire format."""
    buf = io.BytesIO()
    xyz = raw.xyz_mm if raw.xyz_mm is not None else np.zeros((0, 0, 3), np.float32)
    np.savez(buf, intensity=raw.intensity, xyz_mm=xyz, frame_id=np.int64(raw.frame_id))
    return buf.getvalue()


class RemoteBackend:
    def __init__(self, url: str, connect_timeout_s: float = 2.0) -> None:
        self.url = url.rstrip("/")
        self._http = httpx.Client(timeout=httpx.Timeout(30.0, connect=connect_timeout_s))

    def connect(self) -> None:
        try:
            self._http.get(f"{self.url}/health").raise_for_status()
        except httpx.HTTPError as e:
            raise CameraFault(f"the camera at {self.url} does not answer ({type(e).__name__})") from e

    def configure(self) -> None:
        """The serving side configured its device."""

    def trigger(self) -> int:
        r = self._http.post(f"{self.url}/trigger")
        r.raise_for_status()
        return int(r.json()["frame_id"])

    def fetch(self, timeout_s: float) -> RawFrame:
        try:
            r = self._http.get(f"{self.url}/frame", params={"timeout": f"{timeout_s:.3f}"}, timeout=timeout_s + 5.0)
        except httpx.TimeoutException as e:
            raise BackendTimeout() from e
        if r.status_code == 504:
            raise BackendTimeout()
        r.raise_for_status()
        with np.load(io.BytesIO(r.content)) as z:
            xyz = z["xyz_mm"]
            return RawFrame(z["intensity"], xyz if xyz.size else None, None, int(z["frame_id"]), time.monotonic())

    def close(self) -> None:
        self._http.close()
