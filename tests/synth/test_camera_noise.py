"""Camera geometry against pyrender images, and the sensor model against its formulas."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from synth.camera import Intrinsics, crop_from_frame, crop_intrinsics, cube_box, frame_box_in_crop, project
from synth.noise import apply_noise, projector_shadow, ray_angle
from synth.scene import DepthScene, unit
from synth.settings import Noise

K = Intrinsics(575.0, 570.0, 311.3, 245.8, 640, 480)


def _sphere_scene(center: np.ndarray, radius: float) -> np.ndarray:
    """Matrix placing a unit shape (sphere, box) at ``center`` with size ``radius``."""
    m = np.eye(4)
    m[:3, :3] *= radius
    m[:3, 3] = center
    return m


def test_pyrender_projection_matches_opencv_convention() -> None:
    """A sphere on the optical axis is centred on (cx, cy) to a tenth of a pixel (fractional cx, cy
    catch a half-pixel slip); off the axis it lands where project() says, so no axis is flipped."""
    import skeletons

    scene = DepthScene(skeletons.load("mouse"))
    for center, tol in ((np.array([0.0, 0.0, 0.7]), 0.1), (np.array([0.07, -0.045, 0.7]), 0.6)):
        depth = scene.render(K, np.zeros((0, 3)), {"sphere": [_sphere_scene(center, 0.04)]}, 0.1, 3.0)
        v, u = np.nonzero(depth)
        assert len(u) > 2000
        assert np.abs(np.array([u.mean(), v.mean()]) - project(K, center)).max() < tol
    assert abs(depth[depth > 0].min() - (0.7 - 0.04)) < 1.5e-3  # the sphere's front, up to tessellation


def test_roi_render_equals_crop_of_full_frame() -> None:
    import skeletons
    scene = DepthScene(skeletons.load("mouse"))
    center = np.array([-0.05, 0.03, 0.65])
    shapes = {"sphere": [_sphere_scene(center + [0.01, 0, 0], 0.02)],
              "box": [_sphere_scene(center + [0, 0, 0.05], 0.1)]}
    box = cube_box(K, center, 0.12)
    kc = crop_intrinsics(K, box, 96)
    roi = scene.render(kc, np.zeros((0, 3)), shapes, 0.1, 3.0)
    full = crop_from_frame(scene.render(K, np.zeros((0, 3)), shapes, 0.1, 3.0), K, box, 96)
    same = np.abs(roi - full) < 1e-3
    edges = cv2.dilate((cv2.morphologyEx(roi, cv2.MORPH_GRADIENT, np.ones((3, 3))) > 0.005).astype(np.uint8), np.ones((3, 3)))
    assert same[edges == 0].mean() > 0.995 and same.mean() > 0.95  # resampling differs only at depth edges
    back = frame_box_in_crop(K, kc)
    assert np.allclose(back.as_array(), box.as_array())


def _plane(z: float, n: int = 128) -> tuple[np.ndarray, Intrinsics]:
    return np.full((n, n), z, np.float32), Intrinsics(580.0, 580.0, n / 2, n / 2, n, n)


QUIET = dict(lateral_px=0.0, dropout=0.0, blobs=0.0, shadow=False, grazing_deg=90.0)


def test_axial_noise_follows_nguyen_model() -> None:
    depth, k = _plane(1.0, 256)
    noisy = apply_noise(depth, k, Noise(disparity_step=0.0, **QUIET), np.random.default_rng(0))
    expect = 0.0012 + 0.0019 * (1.0 - 0.4) ** 2
    assert abs(noisy.std() / expect - 1) < 0.05 and abs(noisy.mean() - 1.0) < 1e-4


def test_disparity_quantisation_step() -> None:
    """Depth from 1/8-px disparity: levels z = f b / d, about z^2 / (8 f b) apart (1 mm at 0.6 m)."""
    rng = np.random.default_rng(1)
    depth = np.repeat(np.linspace(0.59, 0.61, 256, dtype=np.float32)[:, None], 16, 1)  # a gentle ramp
    k = Intrinsics(580.0, 580.0, 8, 128, 16, 256)
    out = apply_noise(depth, k, Noise(axial=(0.0, 0.0, 0.0), **QUIET), rng)
    fb = 580.0 * 0.075
    levels = np.unique(out)
    assert np.allclose(fb / levels / 0.125, np.round(fb / levels / 0.125), atol=1e-2)
    gap = np.diff(levels).mean()
    assert abs(gap / (0.6**2 / (8 * fb)) - 1) < 0.05 and abs(gap - 0.001) < 0.00005


def test_projector_shadow_width() -> None:
    """Background right of a near box loses f b (1/z1 - 1/z2) pixels."""
    depth = np.full((40, 200), 1.2, np.float32)
    depth[:, 50:100] = 0.6
    shadow = projector_shadow(depth, 580.0, 0.075, 1.0)
    width = shadow[20, 100:].sum()
    assert abs(width - 580 * 0.075 * (1 / 0.6 - 1 / 1.2)) <= 1
    assert not shadow[:, :100].any()


def test_ray_angle_on_tilted_plane() -> None:
    """A plane tilted by 60 degrees about the image's vertical axis, seen head-on at its centre."""
    n = 101
    k = Intrinsics(500.0, 500.0, 50, 50, n, n)
    ang = np.radians(60)
    normal = np.array([np.sin(ang), 0, -np.cos(ang)])
    u, v = np.meshgrid(np.arange(n), np.arange(n))
    rays = np.stack([(u - 50) / 500, (v - 50) / 500, np.ones_like(u, float)], -1)
    z = (normal @ np.array([0, 0, 1.0])) / (rays @ normal)  # plane through (0, 0, 1)
    got = ray_angle(z.astype(np.float32), k)
    expect = np.arccos(np.abs(rays @ normal) / np.linalg.norm(rays, axis=-1))
    assert np.abs(got - expect)[2:-2, 2:-2].max() < 1e-3


@pytest.mark.parametrize("model", ["structured_light", "light_field"])
def test_noise_keeps_holes_and_range(model: str) -> None:
    depth, k = _plane(0.8)
    depth[:10] = 0
    out = apply_noise(depth, k, Noise(model=model, range=(0.35, 4.0)), np.random.default_rng(3))
    assert (out[:8] == 0).all() and out.dtype == np.float32
    assert 0.7 < np.median(out[out > 0]) < 0.9


def test_unit_box_has_unit_volume() -> None:
    assert unit("box").volume == pytest.approx(1.0)
