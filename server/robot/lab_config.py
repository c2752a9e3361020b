"""A lab's hardware config (TOML): where the YuMi and the PhoXi are, the camera calibration, the safety limits.

```toml
[yumi]
host = "192.168.125.1"
port = 80
user = "Default User"
password_env = "SGTM_YUMI_PASSWORD"   # or password = "..."

[phoxi]
backend = "genicam"                   # harvesters + a GenTL producer
device_id = "2019-09-051-LC3"
gentl_producer = "/opt/mvIMPACT_Acquire/lib/x86_64/mvGenTLProducer.cti"

[calibration]
file = "phoxi_calibration.json"       # relative to this file

[safety]
workspace_x_m = [0.12, 0.68]
workspace_y_m = [-0.55, 0.55]
workspace_z_m = [0.02, 0.75]
max_speed_mps = 0.5
max_grip_force_n = 20
```
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from server.core import Arm
from server.robot.phoxi.calibration import CameraCalibration
from server.robot.phoxi.camera import PhoXiCamera
from server.robot.phoxi.genicam import HarvestersBackend
from server.robot.phoxi.phoxi_api import PhoXiApiBackend
from server.robot.phoxi.remote import RemoteBackend
from server.robot.yumi.driver import WorkspaceBox, YumiConfig, YumiSafety
from server.robot.yumi.rws import RwsConfig


class LabConfigError(ValueError):
    """A lab config that cannot be used; the message names the section and key."""


@dataclass(frozen=True)
class PhoXiSettings:
    backend: str = "genicam"  # or "phoxi-api" (Photoneo's API), or "remote" (the HIL simulator's, over HTTP)
    device_id: str | None = None
    gentl_producer: str = ""
    url: str = ""  # the remote backend's address


@dataclass(frozen=True)
class LabConfig:
    """The parsed lab config: the YuMi driver's config, the camera's settings and the calibration file."""

    yumi: YumiConfig
    phoxi: PhoXiSettings
    calibration_file: Path
    source: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, str]:
        """What is attached, without secrets: for the dashboard and the health check."""
        cam = self.phoxi.url if self.phoxi.backend == "remote" else (self.phoxi.device_id or "the first GenICam device")
        name = self.source.name if self.source is not None else "lab config"
        return {"yumi": self.yumi.rws.base_url, "phoxi": cam, "phoxi_backend": self.phoxi.backend, "config": name}

    def camera(self, harvester_factory: Callable[[], Any] | None = None) -> PhoXiCamera:
        """The configured PhoXi (not yet connected); raises ``CalibrationError`` for a bad calibration file."""
        calibration = CameraCalibration.load(self.calibration_file)
        if self.phoxi.backend == "remote":
            return PhoXiCamera(RemoteBackend(self.phoxi.url), calibration)
        if self.phoxi.backend == "phoxi-api":
            return PhoXiCamera(PhoXiApiBackend(self.phoxi.device_id or ""), calibration)
        backend = HarvestersBackend(self.phoxi.gentl_producer, self.phoxi.device_id, harvester_factory)
        return PhoXiCamera(backend, calibration)

    @classmethod
    def load(cls, path: str | Path) -> LabConfig:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text())
        except OSError as e:
            raise LabConfigError(f"lab config {p}: {e.strerror}") from e
        except tomllib.TOMLDecodeError as e:
            raise LabConfigError(f"lab config {p}: not TOML ({e})") from e
        return cls.from_dict(data, base=p.parent, source=p)

    @classmethod
    def from_dict(cls, d: dict[str, Any], base: Path = Path("."), source: Path | None = None) -> LabConfig:
        yumi, phoxi, cal, safety = (_section(d, k) for k in ("yumi", "phoxi", "calibration", "safety"))
        host = _get(yumi, "yumi", "host", str)
        port = _get(yumi, "yumi", "port", int, 80)
        password = yumi.get("password")
        env = yumi.get("password_env")
        if env is not None:
            password = os.environ.get(str(env))
            if password is None:
                raise LabConfigError(f"[yumi] password_env: the environment variable {env} is not set")
        rws = RwsConfig(
            base_url=f"http://{host}:{port}",
            user=_get(yumi, "yumi", "user", str, RwsConfig.user),
            password=str(password) if password is not None else RwsConfig.password,
        )
        box = WorkspaceBox(
            _pair(safety, "workspace_x_m", WorkspaceBox.x_m),
            _pair(safety, "workspace_y_m", WorkspaceBox.y_m),
            _pair(safety, "workspace_z_m", WorkspaceBox.z_m),
        )
        limits = YumiSafety(
            boxes={a: box for a in Arm},
            max_speed_mps=_get(safety, "safety", "max_speed_mps", float, YumiSafety.max_speed_mps),
            max_grip_force_n=_get(safety, "safety", "max_grip_force_n", float, YumiSafety.max_grip_force_n),
        )
        if not 0 < limits.max_speed_mps <= 1.5:
            raise LabConfigError("[safety] max_speed_mps must be in (0, 1.5] m/s (the YuMi's top TCP speed)")
        if not 0 <= limits.max_grip_force_n <= 20:
            raise LabConfigError("[safety] max_grip_force_n must be in [0, 20] N (the SmartGripper's range)")
        backend = _get(phoxi, "phoxi", "backend", str, "genicam")
        if backend not in ("genicam", "phoxi-api", "remote"):
            raise LabConfigError(
                f"[phoxi] backend {backend!r}: supported are 'genicam' (harvesters + a GenTL producer), "
                "'phoxi-api' (Photoneo's API, PhoXi Control running) and 'remote'"
            )
        if backend == "phoxi-api" and not phoxi.get("device_id"):
            raise LabConfigError("[phoxi] device_id: the phoxi-api backend needs the device's id in PhoXi Control")
        url = _get(phoxi, "phoxi", "url", str, "")
        if backend == "remote" and not url.startswith("http"):
            raise LabConfigError("[phoxi] url: the remote backend needs the camera's http:// address")
        cam = PhoXiSettings(backend, phoxi.get("device_id"), _get(phoxi, "phoxi", "gentl_producer", str, ""), url)
        mailbox = replace(
            YumiConfig().mailbox,
            ack_factor=_get(yumi, "yumi", "ack_timeout_factor", float, YumiConfig().mailbox.ack_factor),
            ack_margin_s=_get(yumi, "yumi", "ack_margin_s", float, YumiConfig().mailbox.ack_margin_s),
        )
        cal_file = Path(_get(cal, "calibration", "file", str))
        if not cal_file.is_absolute():
            cal_file = base / cal_file
        return cls(replace(YumiConfig(), rws=rws, safety=limits, mailbox=mailbox), cam, cal_file, source)


def _section(d: dict[str, Any], name: str) -> dict[str, Any]:
    s = d.get(name, {})
    if not isinstance(s, dict):
        raise LabConfigError(f"[{name}] must be a table")
    return s


def _get(s: dict[str, Any], section: str, key: str, kind: type, default: Any = ...) -> Any:
    if key not in s:
        if default is ...:
            raise LabConfigError(f"[{section}] {key} is missing")
        return default
    v = s[key]
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if not isinstance(v, kind) or (isinstance(v, bool) and kind is not bool):
        raise LabConfigError(f"[{section}] {key} must be a {kind.__name__}, got {v!r}")
    return v


def _pair(s: dict[str, Any], key: str, default: tuple[float, float]) -> tuple[float, float]:
    v = s.get(key, list(default))
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int | float) for x in v) and v[0] < v[1]):
        raise LabConfigError(f"[safety] {key} must be [low, high] in metres, got {v!r}")
    return float(v[0]), float(v[1])
