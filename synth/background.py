"""Background geometry per object kind, as camera-frame matrices of unit shapes (box, cylinder,
sphere): a cage floor and walls (mouse), a tank (fish), a forearm and clutter (hand)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from synth.settings import Background

Shapes = dict[str, list[np.ndarray]]


def _frame(z_axis: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A rotation whose third column is ``z_axis``, spun randomly about it."""
    z = z_axis / np.linalg.norm(z_axis)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    spin = Rotation.from_rotvec(z * rng.uniform(0, 2 * np.pi)).as_matrix()
    return spin @ np.stack([x, np.cross(z, x), z], 1)


def _shape(rotation: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation @ np.diag(size)
    m[:3, 3] = center
    return m


def floor_and_walls(rng: np.random.Generator, bg: Background, center: np.ndarray, up: np.ndarray,
                    floor_height: float) -> Shapes:
    """A floor slab whose top is ``floor_height`` along ``up``, and maybe walls standing on it."""
    rot = _frame(up, rng)
    base = center + (floor_height - center @ up) * up
    slab = 0.02
    boxes = [_shape(rot, base - up * slab / 2 + rot[:, :2] @ rng.uniform(-0.1, 0.1, 2), np.array([0.8, 0.8, slab]))]
    if rng.random() < bg.walls:
        for _ in range(rng.integers(1, 3)):
            away = rot[:, :2] @ rng.normal(size=2)
            away /= np.linalg.norm(away)
            dist = rng.uniform(*bg.wall_distance)
            wall_rot = np.stack([np.cross(up, away), away, up], 1)
            height = rng.uniform(0.06, 0.2)
            boxes.append(_shape(wall_rot, base + away * (dist + 0.005) + up * height / 2, np.array([0.8, 0.01, height])))
    return {"box": boxes}


def arm_and_clutter(rng: np.random.Generator, bg: Background, root: np.ndarray, scale: float,
                    target: np.ndarray) -> Shapes:
    """A forearm (cylinder) leaving the root link, a torso-like slab and clutter behind the object."""
    axis0 = -root[:3, 1]
    bend = Rotation.from_rotvec(np.radians(bg.arm_bend_deg) * rng.uniform(-1, 1, 3) * np.array([1, 0.3, 1])).as_matrix()
    axis = root[:3, :3] @ bend @ root[:3, :3].T @ axis0
    axis = axis + np.array([0.0, 0.0, max(0.0, 0.3 - axis[2])])  # the forearm leaves away from the camera:
    axis /= np.linalg.norm(axis)  # the hand stays the nearest thing, as in NYU's frames
    start = root[:3, :3] @ (scale * np.array(bg.arm_start)) + root[:3, 3]
    r = scale * rng.uniform(*bg.arm_radius)
    shapes: Shapes = {"cylinder": [], "box": [], "sphere": []}
    rot = _frame(axis, rng)
    size = np.array([r, r * rng.uniform(0.8, 1.0), bg.arm_length])
    shapes["cylinder"].append(_shape(rot, start + axis * bg.arm_length / 2, size))
    shapes["sphere"].append(_shape(rot, start + axis * 0.01, np.array([r * 1.1, r * 1.1, r * 1.3])))  # wrist
    if rng.random() < 0.5:
        depth = rng.uniform(0.25, 0.5)
        where = target + np.r_[rng.uniform(-0.2, 0.2, 2), depth]
        shapes["box"].append(_shape(_frame(np.array([0, 0, 1.0]), rng), where, np.array([0.4, 0.6, 0.2])))  # a torso
    for _ in range(rng.integers(0, bg.clutter + 1)):
        kind = "box" if rng.random() < 0.6 else "sphere"
        size = rng.uniform(0.02, 0.15, 3) if kind == "box" else np.full(3, rng.uniform(0.02, 0.08))
        where = target + np.r_[rng.uniform(-0.35, 0.35, 2), rng.uniform(0.15, 0.9)]
        shapes[kind].append(_shape(Rotation.from_rotvec(rng.normal(size=3)).as_matrix(), where, size))
    return shapes
