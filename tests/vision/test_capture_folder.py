"""Capture folders: what the simulator writes reads back exactly; broken folders get errors naming the file."""

import json

import numpy as np
import pytest

from server.sim import scene_files
from server.vision.capture_folder import CaptureFolderError, load_frame, load_labels

from .conftest import frame_of, lead_into_curl


@pytest.fixture
def folder(tmp_path, renderer):
    frame, cap = frame_of(renderer, lead_into_curl())
    scene_files.write_frame(tmp_path, cap, frame.truth)
    return tmp_path, cap


def test_round_trip(folder):
    path, cap = folder
    frame = load_frame(path)
    assert np.array_equal(frame.gray, cap.gray)
    assert np.array_equal(frame.depth, cap.depth)
    assert np.array_equal(frame.points, cap.points)
    assert np.allclose(frame.camera.T_base_camera, cap.camera.T_base_camera)
    p = np.array([0.4, 0.1, 0.01])
    assert frame.camera.project(p)[0] == pytest.approx(cap.camera.project(p)[0])
    gt, raw = load_labels(path)
    assert len(gt.endpoints) == 2 and raw["crossings"]
    assert not list(path.glob(".*.tmp"))  # atomic writes leave no temporaries


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("depth.npy", None, "depth.npy: missing"),
        ("gray.png", b"not a png", "gray.png: not a readable image"),
        ("points.npy", b"garbage", "points.npy: unreadable"),
        ("camera.json", b"{not json", "camera.json: invalid JSON"),
        ("camera.json", b'{"intrinsics": {}}', "camera.json: missing or bad field"),
    ],
)
def test_broken_files_are_named(folder, name, content, message):
    path, _ = folder
    if content is None:
        (path / name).unlink()
    else:
        (path / name).write_bytes(content)
    with pytest.raises(CaptureFolderError, match=message):
        load_frame(path)


def test_shape_mismatch_and_bad_labels(folder):
    path, _ = folder
    np.save(path / "depth.npy", np.zeros((10, 10), np.float32))
    with pytest.raises(CaptureFolderError, match="shapes disagree"):
        load_frame(path)
    (path / "labels.json").write_text(json.dumps({"endpoints": [{"px": [1]}], "knots": []}))
    with pytest.raises(CaptureFolderError, match=r"labels\.json: not in the perception schema"):
        load_labels(path)
