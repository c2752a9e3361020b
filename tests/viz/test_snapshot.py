"""Scene updates from a real simulated capture: the downsampled cloud, detections lifted to 3-D, the grippers and
the simulator's cable."""

import numpy as np
import pytest

from server.core import TrialSpec
from server.robot.sim_session import build_sim_session
from server.sgtm.context import frame_of
from server.sgtm.events import Captured, Perceived, StopChecked
from server.vision.backends import make
from server.viz.snapshot import FeedConfig, SceneFeed, downsample_cloud, lift


@pytest.fixture(scope="module")
def session():
    s = build_sim_session(TrialSpec(tier=1, seed=3))
    yield s
    s.close()


async def test_a_capture_and_its_detections_become_a_3d_scene(session) -> None:
    feed = SceneFeed(FeedConfig(max_cloud_points=20_000))
    obs = await session.camera.capture()
    state, truth = await session.robot.state(), session.truth.cable_points()
    ev = Captured(frame_id=obs.frame_id, purpose="perceive", t=1.5).model_dump(mode="json")
    up = await feed.update(ev, obs, state, truth)
    pts, rgb = up["cloud"]
    assert 5_000 < len(pts) <= 20_000 and pts.dtype == np.float32 and rgb.shape == (len(pts), 3)
    assert np.percentile(pts[:, 2], 50) == pytest.approx(0.0, abs=0.005)  # mostly the table
    cable = up["cable"]
    assert cable.shape[1] == 3 and len(cable) > 50
    assert set(up["grippers"]) == {"left", "right"}
    assert up["grippers"]["left"]["grip"] in ("open", "cage", "pinch")

    percept = make("classical").perceive(frame_of(obs, None))
    ev = Perceived(
        frame_id=obs.frame_id,
        endpoints=[e.to_dict() for e in percept.endpoints],
        knots=[k.to_dict() for k in percept.knots],
        compute_s=0.1,
        t=1.6,
    )
    det = (await feed.update(ev.model_dump(mode="json"), None, state, truth))["detections"]
    assert len(det["endpoints"]) == len(percept.endpoints) >= 1
    ends = np.array([truth[0], truth[-1]])
    for p in det["endpoints"]:  # each lifted endpoint lies at one of the cable's true ends
        assert np.min(np.linalg.norm(ends[:, :2] - np.asarray(p)[:2], axis=1)) < 0.04
    for k in det["knots"]:
        assert all(0.005 <= s <= 0.5 for s in k["size"]) and k["class"]


async def test_the_voxel_grid_spaces_points_evenly_and_keeps_the_cap(session) -> None:
    obs = await session.camera.capture()
    pts, rgb = downsample_cloud(obs, 50_000, voxel_m=0.008)
    cells = np.floor(pts / 0.008).astype(np.int64)
    assert len(np.unique(cells, axis=0)) >= 0.95 * len(pts)  # about one point per 8 mm cube
    assert rgb.dtype == np.uint8 and rgb.shape == pts.shape
    capped, _ = downsample_cloud(obs, 2_000, voxel_m=0.008)
    assert len(capped) <= 2_000
    strided, _ = downsample_cloud(obs, 2_000)  # without a voxel size: the pixel grid
    assert len(strided) <= 2_000


async def test_a_stop_check_carries_its_crop(session) -> None:
    feed = SceneFeed()
    corners = [[0.1 * (i & 4), 0.1 * (i & 2), 0.1 * (i & 1)] for i in range(8)]
    up = await feed.update(
        StopChecked(
            frame_id=0,
            segment=1,
            remaining_m=1.0,
            result={"decision": "knot"},
            compute_s=0.01,
            crop={"corners_m": corners, "corners_px": []},
        ).model_dump(mode="json"),
        None,
        await session.robot.state(),
    )
    assert up["crop"] == {"corners_m": corners, "decision": "knot"}
    assert "cable" not in up  # no ground truth: hardware


async def test_lift_uses_the_nearest_pixel_with_depth(session) -> None:
    obs = await session.camera.capture()
    v, u = np.argwhere(obs.depth > 0)[len(np.argwhere(obs.depth > 0)) // 2]
    assert lift(obs, (u, v), 3) == pytest.approx([round(float(x), 4) for x in obs.points[v, u]])
    assert lift(obs, (-5, 10), 3) is None
