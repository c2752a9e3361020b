"""The renderer agrees with the geometry it draws: pixel counts, depth, the point cloud, grippers, sensor effects."""

import numpy as np
import pytest

from server.core import Arm
from server.sim.render import PixelKind, Renderer, SensorConfig
from server.sim.world import World

R = 0.0025


def _straight(length: float = 0.6, z: float = R, angle: float = 0.5) -> np.ndarray:
    """A straight cable through the workspace centre, at an angle to the pixel grid (no row aliasing)."""
    t = np.linspace(-length / 2, length / 2, 201)
    return np.column_stack([0.45 + t * np.sin(angle), t * np.cos(angle), np.full(201, z)])


def _segment_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("pij,ij->pi", points[:, None, :] - a[None], ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=-1), axis=1)


@pytest.fixture(scope="module")
def renderer():
    return Renderer()


def test_cable_pixel_count_and_depth_match_its_projected_size(renderer):
    cable = _straight(0.6)
    cap = renderer.render_cable(cable)
    f = renderer.camera.intrinsics.fx
    z = 1.2 - R
    plugs = sum(np.pi * (c.radius_m * f / z) ** 2 for c in renderer.cable.connectors)
    expected = 0.6 * 2 * R * (f / z) ** 2 + plugs
    cable_px = np.count_nonzero(cap.kind == PixelKind.CABLE)
    assert cable_px == pytest.approx(expected, rel=0.05)
    d = cap.depth[(cap.kind == PixelKind.CABLE) & (cap.depth > 0)]
    assert d.min() >= 1.2 - 2 * 0.0065 - 0.003  # the plug tops, minus noise
    assert d.max() <= 1.2 + 0.003
    # Arclength labels run along the cable from the first end.
    arc = cap.arclength[cap.kind == PixelKind.CABLE]
    assert np.nanmin(arc) == pytest.approx(0.0, abs=0.01) and np.nanmax(arc) == pytest.approx(0.6, abs=0.01)


def test_point_cloud_lies_on_the_cable_surface_within_noise(renderer):
    wave = 0.05 + 0.02 * np.sin(np.linspace(0, 6, 201))
    cable = np.column_stack([np.full(201, 0.4), np.linspace(-0.3, 0.3, 201), wave])
    cap = renderer.render_cable(cable)
    sel = (cap.kind == PixelKind.CABLE) & (cap.depth > 0) & np.isfinite(cap.arclength)
    arc = cap.arclength[sel]
    body = (arc > 0.03) & (arc < 0.57)  # away from the plugs
    pts = cap.points[sel][body].astype(np.float64)
    off = _segment_distance(pts[::7], cable) - R
    assert np.median(np.abs(off)) < 0.001
    assert np.quantile(np.abs(off), 0.99) < 0.003
    table = cap.points[(cap.kind == PixelKind.TABLE) & (cap.depth > 0)][::97]
    assert np.abs(table[:, 2]).max() < 0.004


def test_sensor_effects_noise_dropout_and_shadows(renderer):
    lifted = _straight(0.6, z=0.1)  # 10 cm above the table: it shadows the projector's light on the table
    cap = renderer.render_cable(lifted)
    table = cap.kind == PixelKind.TABLE
    invalid_table = table & (cap.depth == 0)
    assert invalid_table.sum() > 500  # the projector shadow of a 5 mm cable 10 cm up
    clean = Renderer(
        sensor=SensorConfig(
            shadows=False, depth_noise_m=0.0, depth_step_m=0.0, min_cos_incidence=0.0, intensity_noise=0.0
        )
    )
    cap0 = clean.render_cable(lifted)
    assert np.count_nonzero((cap0.kind == PixelKind.TABLE) & (cap0.depth == 0)) == 0
    # Grazing angles lose depth at the cable's silhouette; noise is of the configured size.
    edge = (cap.kind == PixelKind.CABLE) & (cap.depth == 0)
    assert edge.sum() > 0
    both = table & (cap.depth > 0) & (cap0.depth > 0)
    assert np.std(cap.depth[both] - cap0.depth[both]) == pytest.approx(0.0005, rel=0.3)
    q = cap.depth[both][:1000].astype(np.float64) / 1e-4
    assert np.abs(q - np.round(q)).max() < 0.02  # quantised to 0.1 mm (float32 rounding aside)
    # Intensity: light-gray cable on a black table.
    assert np.median(cap.gray[cap.kind == PixelKind.CABLE]) > 150
    assert np.median(cap.gray[table]) < 30


def test_world_frames_show_the_grippers(renderer):
    world = World()
    world.place_grippers({Arm.LEFT: np.array([0.45, 0.2, 0.3, 0.0]), Arm.RIGHT: np.array([0.45, -0.2, 0.3, 0.0])})
    cap = renderer.render_world(world)
    for kind in (PixelKind.LEFT_GRIPPER, PixelKind.RIGHT_GRIPPER):
        px = cap.kind == kind
        assert px.sum() > 300
        z = cap.points[px & (cap.depth > 0)][:, 2]
        assert z.min() > 0.28 and z.max() < 0.42  # from the jaws up to the palm
    # The serpentine from reset lies on the table.
    assert np.count_nonzero(cap.kind == PixelKind.CABLE) > 5000
    assert set(np.unique(cap.kind)) <= {int(k) for k in PixelKind}
