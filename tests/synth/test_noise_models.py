"""Time-of-flight, active-stereo and water-surface models against their formulas."""

from __future__ import annotations

import numpy as np
import pytest

from synth.arenas import Water, look_at
from synth.camera import Intrinsics
from synth.noise import apply_noise, depth_edges, fatten, water_dropout
from synth.settings import Noise

QUIET = dict(dropout=0.0, blobs=0.0, grazing_deg=90.0, dark=0.0, multipath=0.0, lateral_px=0.0, shadow=False)
FAR = (0.1, 10.0)


def _k(w: int = 200, h: int = 120, f: float = 426.0) -> Intrinsics:
    return Intrinsics(f, f, w / 2, h / 2, w, h)


def _step(near: float = 0.8, far: float = 1.3, at: int = 100) -> np.ndarray:
    depth = np.full((120, 200), far, np.float32)
    depth[:, :at] = near
    return depth


def test_tof_flying_pixels_only_at_depth_edges() -> None:
    """Mixed depths (between the two surfaces) appear only on the two columns beside the step, on
    about ``flying`` of them, and everything else keeps its exact depth."""
    p = Noise(tof_axial=(0.0, 0.0), flying=0.5, **QUIET)
    depth = _step()
    out = apply_noise(depth, _k(), p, np.random.default_rng(0), 1.0, "tof", FAR)
    mixed = ~(np.isclose(out, 0.8, atol=1e-4) | np.isclose(out, 1.3, atol=1e-4))  # off-axis rays: microns of noise
    cols = np.nonzero(mixed.any(0))[0]
    assert set(cols) <= {99, 100} and mixed.any()
    assert mixed[:, 99:101].mean() == pytest.approx(0.5, abs=0.1)
    assert ((out[mixed] > 0.8) & (out[mixed] < 1.3)).all()
    mask, across = depth_edges(depth, 0.02, 1)
    assert np.array_equal(np.nonzero(mask.any(0))[0], [99, 100]) and np.allclose(across[:, 99], 1.3)


def test_tof_axial_noise_grows_linearly() -> None:
    p = Noise(flying=0.0, **QUIET)
    for z in (1.0, 3.0):
        out = apply_noise(np.full((256, 256), z, np.float32), _k(256, 256), p, np.random.default_rng(1), 1.0, "tof", FAR)
        assert out.std() == pytest.approx(p.tof_axial[0] + p.tof_axial[1] * z, rel=0.05)


def test_tof_multipath_pushes_a_floor_away_beside_a_wall_only() -> None:
    p = Noise(tof_axial=(0.0, 0.0), flying=0.0, **{**QUIET, "multipath": 0.2})
    depth = _step(0.6, 1.0)  # a wall top (left) beside the floor (right)
    out = apply_noise(depth, _k(), p, np.random.default_rng(2), 1.0, "tof", FAR)
    assert (out[:, 101:104] > 1.0 + 1e-3).all()  # floor next to the wall reads farther
    assert np.allclose(out[:, 150:], 1.0, atol=1e-4) and np.allclose(out[:, :95], 0.6, atol=1e-4)  # far away: untouched


def test_stereo_noise_grows_with_depth_squared() -> None:
    """sigma_z = z^2 sigma_d / (f b) for sub-pixel disparity noise sigma_d."""
    p = Noise(subpixel=0.08, fatten_px=0.0, left_band=False, **QUIET)
    k = _k(256, 256)
    for z in (0.8, 2.0):
        out = apply_noise(np.full((256, 256), z, np.float32), k, p, np.random.default_rng(3), 1.0, "active_stereo", FAR)
        assert out.std() == pytest.approx(z**2 * 0.08 / (426.0 * 0.05), rel=0.05)


def test_stereo_left_band_is_f_b_over_z_wide() -> None:
    p = Noise(subpixel=0.0, fatten_px=0.0, **QUIET)
    for z in (0.5, 1.0):
        out = apply_noise(np.full((40, 200), z, np.float32), _k(200, 40), p, np.random.default_rng(4), 1.0, "active_stereo", FAR)
        width = 426.0 * 0.05 / z
        assert (out[:, : int(np.floor(width)) + 1] == 0).all() and (out[:, int(np.ceil(width)) + 1 :] > 0).all()
    crop = apply_noise(np.full((40, 40), 1.0, np.float32), _k(40, 40), p, np.random.default_rng(4), 1.0, "active_stereo",
                       FAR, frame_u0=100.0)
    assert (crop > 0).all()  # a crop far from the frame's left edge has no band


def test_stereo_fattens_near_edges_and_loses_depth_left_of_them() -> None:
    """A near box widens by ``fatten_px`` each side; the far surface left of it loses
    f b (1/z_near - 1/z_far) pixels, which the second imager (to the right) cannot see."""
    depth = np.full((40, 300), 1.2, np.float32)
    depth[:, 100:150] = 0.8
    near = np.nonzero(fatten(depth, 3.0)[20] < 1.0)[0]
    assert (near.min(), near.max()) == (97, 152)
    p = Noise(subpixel=0.0, fatten_px=0.0, left_band=False, **QUIET)
    out = apply_noise(depth, _k(300, 40), p, np.random.default_rng(5), 1.0, "active_stereo", FAR)
    holes = np.nonzero(out[20] == 0)[0]  # the box's own edge pixel may go too (its grazing-angle noise)
    assert 99 <= holes.max() <= 100 and not (out[20, 150:] == 0).any()
    assert len(holes) == pytest.approx(426.0 * 0.05 * (1 / 0.8 - 1 / 1.2), abs=1.5)


def test_water_loses_its_fraction_of_the_surface_and_nothing_outside() -> None:
    k = Intrinsics(500.0, 500.0, 100.0, 100.0, 200, 200)
    cam = look_at(np.zeros(3), np.array([0.0, 0.0, -1.0]), 0.3, 0.0)  # bottom 0.3 m below, looking straight down
    depth = np.full((200, 200), 0.3, np.float32)
    poly = np.array([[-0.03, -0.03], [0.03, -0.03], [0.03, 0.03], [-0.03, 0.03]])
    rng = np.random.default_rng(6)
    waves = np.stack([*(2 * np.pi / 0.006 * np.stack([np.cos(a := rng.uniform(0, 6.3, 8)), np.sin(a)])), rng.uniform(0, 6.3, 8)], 1)
    lost = water_dropout(depth, k, Water(poly, 0.05, 0.2, waves, 0.0), np.linalg.inv(cam))
    inside = np.zeros_like(lost)
    inside[30:170, 30:170] = True  # the polygon at 0.25 m from the camera: +-0.03 m is +-60 px
    assert not lost[~inside].any()
    assert lost[inside].mean() == pytest.approx(0.2, abs=0.08)
    glare = water_dropout(depth, k, Water(poly, 0.05, 0.0, waves, 0.004), np.linalg.inv(cam))
    assert glare[100, 100] and glare.sum() == pytest.approx(np.pi * 8**2, rel=0.2)  # 4 mm at 0.25 m: 8 px
