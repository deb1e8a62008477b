"""How well a posed skeleton explains the depth around it: a confidence in [0, 1] per estimate.

Three agreements, each in [0, 1], multiplied (any one failing sinks it):
- coverage: the fraction of the object's points in the cube (its height band above the floor, or
  the nearest depth layer) that lie within the body's girth of the predicted bones: a wall top or a
  table edge is long and straight, and a mouse-shaped pose leaves most of it unexplained;
- support: the fraction of predicted keypoints that lie under observed object surface, no deeper
  than the body is thick (a pose over the floor or in the air is not supported);
- agreement: the two passes (detected centre, then re-centred) give the same keypoints, within
  the body's girth (a network on something it never saw jumps between passes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from infer.detect import Plane, Target, floor_margin
from infer.reach import segment_distance, skeleton_segments
from synth.camera import Intrinsics, cube_box, project

MAX_POINTS = 4000  # object points sampled per estimate


@dataclass(frozen=True)
class Confidence:
    """The three agreements (see the module's docstring) and their product, ``value``."""

    coverage: float
    support: float
    agreement: float

    @property
    def value(self) -> float:
        return float(self.coverage * self.support * self.agreement)


def _window(depth: np.ndarray, k: Intrinsics, center: np.ndarray, cube_mm: float) -> tuple[np.ndarray, int, int, int]:
    """The cube's image square of ``depth`` at a stride keeping it under MAX_POINTS pixels."""
    box = cube_box(k, center, cube_mm)
    h, w = depth.shape
    u0, v0 = max(int(box.u0), 0), max(int(box.v0), 0)
    u1, v1 = min(int(box.u0 + box.size) + 1, w), min(int(box.v0 + box.size) + 1, h)
    s = max(1, int(np.ceil(np.sqrt(max((u1 - u0) * (v1 - v0), 1) / MAX_POINTS))))
    return depth[v0:v1:s, u0:u1:s].astype(np.float32), u0, v0, s


def object_points(depth: np.ndarray, k: Intrinsics, center: np.ndarray, t: Target, plane: Plane | None) -> np.ndarray:
    """Points (N, 3) mm that may be the object in the cube around ``center``: with a floor plane,
    those within the skeleton's height band above it; else the nearest layer (``t.gate_mm``)."""
    win, u0, v0, s = _window(depth, k, center, t.cube_mm)
    v, u = np.nonzero((win > 0) & (np.abs(win - center[2]) < t.cube_mm / 2))
    z = win[v, u]
    pts = np.stack([(u * s + u0 - k.cx) * z / k.fx, (v * s + v0 - k.cy) * z / k.fy, z], 1)
    if plane is not None:
        h = pts @ plane[0] - plane[1]
        lo, hi = t.reach.band(0.0)
        m = floor_margin(z)
        return pts[(h > lo + m) & (h < hi + m)]
    if len(z) == 0:
        return pts
    return pts[z <= np.percentile(z, 2) + (t.gate_mm if t.gate_mm > 0 else t.cube_mm / 2)]


def support(depth: np.ndarray, k: Intrinsics, keypoints: np.ndarray, thickness: float) -> float:
    """Fraction of keypoints (T, 3) mm whose pixel sees a surface at most ``thickness`` mm in front
    of them and not behind them (beyond the noise margin): a keypoint inside the observed body."""
    uv = np.round(project(k, keypoints)).astype(int)
    h, w = depth.shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h) & (keypoints[:, 2] > 0)
    ok = 0
    for (u, v), kp in zip(uv[inside], keypoints[inside], strict=True):
        patch = depth[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
        seen = patch[patch > 0]
        if len(seen):
            gap = kp[2] - float(np.median(seen))  # > 0: the keypoint lies behind the surface
            ok += -floor_margin(kp[2]) <= gap <= thickness + floor_margin(kp[2])
    return ok / len(keypoints)


def confidence(depth: np.ndarray, k: Intrinsics, keypoints: np.ndarray, first: np.ndarray | None,
               parents: tuple[int, ...], t: Target, plane: Plane | None) -> Confidence:
    """The agreements of keypoints (T, 3) mm (and the first pass's ``first``, or None) with a frame
    (H, W) mm; ``plane``: the floor (top view) or None (front view)."""
    girth = t.reach.girth
    pts = object_points(depth, k, keypoints.mean(0), t, plane)
    if len(pts) < 10:
        return Confidence(0.0, 0.0, 0.0)
    a, b = skeleton_segments(parents, keypoints.astype(np.float64))
    dist = segment_distance(pts.astype(np.float64), a, b)
    coverage = float((dist < 1.5 * girth + floor_margin(pts[:, 2])).mean())
    sup = support(depth, k, keypoints, 2 * girth + t.reach.depth)
    agree = 1.0 if first is None else float(np.exp(-(np.linalg.norm(keypoints - first, axis=1).mean() / girth) ** 2))
    return Confidence(coverage, sup, agree)
