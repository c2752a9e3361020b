"""The camera's calibration file: ``T_base_camera``, intrinsics, distortion, image shape, crop and date (JSON)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from server.core.camera import Intrinsics


class CalibrationError(ValueError):
    """A calibration file that cannot be used, with the field at fault."""


def _crop(value: Any) -> tuple[int, int, int, int] | None:
    if value is None:
        return None
    u0, v0, w, h = (int(x) for x in value)
    return u0, v0, w, h


@dataclass(frozen=True)
class CameraCalibration:
    """Where the camera is (base frame) and how it projects, for the full sensor image; ``crop`` is (u0, v0, w, h)
    of the delivered region."""

    T_base_camera: np.ndarray  # 4 x 4
    intrinsics: Intrinsics  # of the full sensor image
    distortion: tuple[float, ...]
    date: str
    crop: tuple[int, int, int, int] | None = None

    def delivered_intrinsics(self) -> Intrinsics:
        """The intrinsics of the delivered (cropped) frame: the principal point moves with the crop's origin."""
        k = self.intrinsics
        if self.crop is None:
            return k
        u0, v0, w, h = self.crop
        return Intrinsics(k.fx, k.fy, k.cx - u0, k.cy - v0, w, h)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraCalibration:
        try:
            t = np.asarray(d["T_base_camera"], dtype=np.float64)
            k = d["intrinsics"]
            shape = d["image_shape"]  # [height, width]
            intr = Intrinsics(
                float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]), int(shape[1]), int(shape[0])
            )
            dist = tuple(float(x) for x in d.get("distortion", []))
            date = str(d["date"])
            crop = _crop(d.get("crop"))
        except KeyError as e:
            raise CalibrationError(f"calibration file: missing field {e.args[0]!r}") from e
        except (TypeError, ValueError, IndexError) as e:
            raise CalibrationError(f"calibration file: malformed value ({e})") from e
        if t.shape != (4, 4) or not np.allclose(t[3], [0, 0, 0, 1]):
            raise CalibrationError("calibration file: T_base_camera must be a 4 x 4 rigid transform")
        r = t[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
            raise CalibrationError("calibration file: T_base_camera's rotation is not a rotation")
        if crop is not None:
            u0, v0, w, h = crop
            if u0 < 0 or v0 < 0 or w <= 0 or h <= 0 or u0 + w > intr.width or v0 + h > intr.height:
                raise CalibrationError(
                    f"calibration file: crop {crop} lies outside the {intr.width} x {intr.height} image"
                )
        return cls(t, intr, dist, date, crop)

    @classmethod
    def load(cls, path: str | Path) -> CameraCalibration:
        p = Path(path)
        try:
            return cls.from_dict(json.loads(p.read_text()))
        except OSError as e:
            raise CalibrationError(f"calibration file {p}: {e.strerror}") from e
        except json.JSONDecodeError as e:
            raise CalibrationError(f"calibration file {p}: not JSON ({e})") from e

    def to_dict(self) -> dict[str, Any]:
        k = self.intrinsics
        return {
            "T_base_camera": self.T_base_camera.tolist(),
            "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
            "image_shape": [k.height, k.width],
            "distortion": list(self.distortion),
            "date": self.date,
            "crop": list(self.crop) if self.crop else None,
        }
