"""Preprocessing: walls above the floor band leave the network input, the object stays."""

from __future__ import annotations

import numpy as np

from synth.camera import Intrinsics
from train.preprocess import crop_from_frame, cube_box, floor_plane, object_crop, percentile


def _scene(k: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A floor tilted 10 degrees at ~700 mm, a 30 mm tall block (the animal), a 150 mm wall; per-pixel labels."""
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
    rx, ry = (u - k.cx) / k.fx, (v - k.cy) / k.fy
    n = np.array([0.0, np.sin(np.radians(10)), -np.cos(np.radians(10))])  # towards the camera
    d = n @ np.array([0.0, 0.0, 700.0])
    z_floor = d / (n[0] * rx + n[1] * ry + n[2])
    x, y = rx * z_floor, ry * z_floor
    animal = (np.abs(x) < 40) & (np.abs(y) < 15)
    wall = (x > 55) & (x < 70)
    z = z_floor.copy()
    for mask, h in ((animal, 30.0), (wall, 150.0)):  # raise along the normal, towards the camera
        z[mask] = d + h  # n.X = d + h on the raised surface: intersect the pixel's ray
        z[mask] /= (n[0] * rx + n[1] * ry + n[2])[mask]
    return z, animal, wall


def test_walls_above_the_band_become_background_and_the_animal_stays() -> None:
    k = Intrinsics(570.0, 570.0, 319.5, 239.5, 640, 480)
    depth, animal, wall = _scene(k)
    center = np.array([0.0, 0.0, 680.0])
    n, d = floor_plane(depth, k, center, 150.0)
    assert abs(abs(n[1]) - np.sin(np.radians(10))) < 0.01  # the floor, not the wall
    img = object_crop(depth, k, center, 150.0, 64, (4.0, 60.0))
    box = cube_box(k, center, 150.0)
    wall_px = crop_from_frame(wall.astype(np.float32), k, box, 64) > 0.5
    animal_px = crop_from_frame(animal.astype(np.float32), k, box, 64) > 0.5
    assert wall_px.sum() > 50 and animal_px.sum() > 50
    assert (img[wall_px] == 1).all()  # background
    assert (img[animal_px] < 0).all()  # nearer than the centre: kept
    plain = object_crop(depth, k, center, 150.0, 64, None)
    assert (plain[wall_px] < 1).mean() > 0.9  # without a floor band the wall is in the input


def test_ball_points_read_only_the_balls_pixels_and_find_all_of_them() -> None:
    """The cube's points within cube/3 of its centre, from the part of the window the ball projects
    to: the same points in the same order as from the whole window in float64 (the oracle below), for
    centres near the image edge, off axis and near the camera (fish: fx 2400 at 280 mm), on float32
    and uint16 frames."""
    from synth.camera import cube_box
    from train.preprocess import _ball_points

    def whole_window(depth: np.ndarray, k: Intrinsics, c: np.ndarray, cube: float) -> np.ndarray:
        box = cube_box(k, c, cube)
        u0, v0 = max(int(np.floor(box.u0)), 0), max(int(np.floor(box.v0)), 0)
        u1, v1 = min(int(np.ceil(box.u0 + box.size)), k.width), min(int(np.ceil(box.v0 + box.size)), k.height)
        win = depth[v0:v1, u0:u1].astype(np.float64)
        v, u = np.nonzero((win > 0) & (np.abs(win - c[2]) < cube / 2))
        z = win[v, u]
        pts = np.stack([(u + u0 - k.cx) * z / k.fx, (v + v0 - k.cy) * z / k.fy, z], 1)
        return pts[np.linalg.norm(pts - c, axis=1) < cube / 3]

    rng = np.random.default_rng(3)
    checked = 0
    for k, cube, z0 in ((Intrinsics(2400.0, 2400.0, 512.0, 512.0, 1024, 1024), 50.0, 280.0),
                        (Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480), 120.0, 700.0)):
        for _ in range(20):
            depth = (z0 + rng.normal(0, cube / 4, (k.height, k.width))).astype(np.float32)
            depth[rng.random(depth.shape) < 0.1] = 0
            uv = rng.uniform([-0.05 * k.width, -0.05 * k.height], [1.05 * k.width, 1.05 * k.height])
            z = z0 + rng.uniform(-cube / 3, cube / 3)
            c = np.array([(uv[0] - k.cx) * z / k.fx, (uv[1] - k.cy) * z / k.fy, z])
            for frame in (depth, np.round(depth).astype(np.uint16)):  # full frames (float32 mm) and stored crops (uint16)
                want, got = whole_window(frame, k, c, cube), _ball_points(frame, k, c, cube)
                assert got.shape == want.shape and np.array_equal(got, want)
            checked += len(want) > 0
    assert checked >= 30  # most centres have points (the rest are off the image)


def test_the_trackers_plane_fit_is_trainings() -> None:
    """``infer.estimator.training_plane`` (all tries at once) against training's RANSAC loop
    (``train.preprocess._dominant_plane``, the oracle) on floors with a body, walls and noise."""
    from infer.estimator import training_plane
    from train.preprocess import _dominant_plane

    rng = np.random.default_rng(1)
    for _ in range(30):
        n_floor, n_body = rng.integers(200, 3000), rng.integers(0, 2000)
        floor = np.c_[rng.uniform(-80, 80, (n_floor, 2)), 700 + rng.normal(0, 2, n_floor)]
        tilt = rng.uniform(-0.3, 0.3, 2)
        floor[:, 2] += floor[:, :2] @ tilt
        body = np.c_[rng.normal(0, 20, (n_body, 2)), 700 - rng.uniform(5, 60, n_body)]
        pts = rng.permutation(np.r_[floor, body])
        (n0, d0), (n1, d1) = _dominant_plane(pts), training_plane(pts)
        np.testing.assert_allclose(n1, n0, atol=1e-12)
        assert abs(d1 - d0) < 1e-9


def test_percentile_is_numpys_to_the_bit() -> None:
    """The gate's near depth (every crop, training's and inference's) must not move: numpy is the oracle,
    on rounded depths (ties), both sides of gamma 0.5, single points and the ends."""
    rng = np.random.default_rng(0)
    for _ in range(3000):
        x = rng.normal(600, 50, int(rng.integers(1, 2000))).round(int(rng.integers(0, 3)))
        q = float(rng.choice([0, 1, 2, 25, 33.3, 50, 75, 99, 100]))
        assert percentile(x, q) == np.percentile(x, q), (len(x), q)
    x32 = rng.normal(600, 50, 500).astype(np.float32)  # handed to numpy
    assert percentile(x32, 2) == np.percentile(x32, 2)
