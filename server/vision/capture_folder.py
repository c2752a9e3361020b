"""Reading a capture folder (``depth.npy``, ``gray.png``, ``points.npy``, ``camera.json``, optional
``labels.json``), as ``sgtm sim scene --out`` writes it and a real capture can be saved."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from server.core import CameraModel
from server.vision.frame import Frame
from server.vision.percept import Percept


class CaptureFolderError(ValueError):
    """A missing or malformed file in a capture folder; the message names the file and the problem."""


def _npy(path: Path, ndim: int, what: str) -> np.ndarray:
    if not path.is_file():
        raise CaptureFolderError(f"{path}: missing ({what})")
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as e:  # numpy raises several types for corrupt files
        raise CaptureFolderError(f"{path}: unreadable .npy ({e.__class__.__name__})") from e
    if arr.ndim != ndim or arr.dtype.kind != "f":
        raise CaptureFolderError(f"{path}: expected a float array with {ndim} dimensions, got {arr.dtype} {arr.shape}")
    return arr


def _json(path: Path) -> dict:
    if not path.is_file():
        raise CaptureFolderError(f"{path}: missing")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CaptureFolderError(f"{path}: invalid JSON ({e})") from e
    if not isinstance(d, dict):
        raise CaptureFolderError(f"{path}: expected a JSON object")
    return d


def load_frame(folder: Path) -> Frame:
    """The frame in ``folder``; raises CaptureFolderError naming the first bad file."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CaptureFolderError(f"{folder}: not a folder")
    depth = _npy(folder / "depth.npy", 2, "H x W depth in metres")
    points = _npy(folder / "points.npy", 3, "H x W x 3 organized point cloud")
    png = folder / "gray.png"
    if not png.is_file():
        raise CaptureFolderError(f"{png}: missing (8-bit intensity image)")
    gray = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    if gray is None:
        raise CaptureFolderError(f"{png}: not a readable image")
    try:
        camera = CameraModel.from_dict(_json(folder / "camera.json"))
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, CaptureFolderError):
            raise
        raise CaptureFolderError(f"{folder / 'camera.json'}: missing or bad field ({e})") from e
    shape = gray.shape
    if depth.shape != shape or points.shape != (*shape, 3) or (camera.height, camera.width) != shape:
        raise CaptureFolderError(
            f"{folder}: frame shapes disagree (gray {shape}, depth {depth.shape}, points "
            f"{points.shape}, camera {camera.height} x {camera.width})"
        )
    return Frame(depth.astype(np.float32), gray, points.astype(np.float32), camera)


def load_labels(folder: Path) -> tuple[Percept, dict]:
    """Ground truth of a simulated capture: the schema's view of it and the raw ``labels.json``."""
    path = Path(folder) / "labels.json"
    raw = _json(path)
    try:
        return truth_from_labels(raw), raw
    except ValueError as e:
        raise CaptureFolderError(f"{path}: {e}") from e


def truth_from_labels(labels: dict) -> Percept:
    """The scoreable ground truth of a ``labels.json``: the visible endpoints and every knot in the frame."""
    gt = Percept.from_dict(labels)
    visible = [bool(e.get("visible", True)) for e in labels["endpoints"]]
    gt.endpoints = [e for e, v in zip(gt.endpoints, visible, strict=True) if v]
    return gt
