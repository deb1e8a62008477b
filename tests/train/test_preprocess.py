"""Preprocessing: walls above the floor band leave the network input, the object stays."""

from __future__ import annotations

import numpy as np

from synth.camera import Intrinsics
from train.preprocess import crop_from_frame, cube_box, floor_plane, object_crop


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
