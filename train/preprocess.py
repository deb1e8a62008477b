"""Deep Prior preprocessing, one code path for training crops and full frames at inference.

A depth image comes with its intrinsics; a stored crop is just a small frame with shifted
intrinsics. The object centre is refined by centre of mass of the depth-gated pixels in a metric
cube; the cube is projected to a square crop, resized, and depth inside the cube mapped to
[-1, 1] (holes and everything behind to the far face, +1). Targets are ``(joints - centre) /
(cube / 2)``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from synth.camera import Intrinsics, crop_from_frame, crop_intrinsics, cube_box


def fit_plane(points: np.ndarray, rng: np.random.Generator, iters: int = 64, tol: float = 4.0) -> tuple[np.ndarray, float]:
    """RANSAC plane (unit normal n, offset d with n.x = d) through most of ``points`` (N, 3) mm,
    the normal pointing to the camera (n_z < 0)."""
    best, best_n, best_d = -1, np.array([0, 0, -1.0]), 0.0
    idx = rng.integers(0, len(points), (iters, 3))
    for a, b, c in idx:
        n = np.cross(points[b] - points[a], points[c] - points[a])
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm * (-1 if n[2] > 0 else 1)
        d = n @ points[a]
        count = int((np.abs(points @ n - d) < tol).sum())
        if count > best:
            best, best_n, best_d = count, n, d
    return best_n, best_d


def percentile(x: np.ndarray, q: float) -> float:
    """``np.percentile(x, q)`` (linear) of a 1-D array, the same float for float64 (as numpy interpolates:
    from the lower neighbour below gamma 0.5, from the upper one above), by one partition instead of its
    general machinery: 0.13 of numpy's time on 600 points (6.2 against 46.9 us; the hand's crops call it
    four times a frame); other dtypes go to numpy."""
    n = len(x)
    if x.dtype != np.float64 or x.ndim != 1 or n == 0:
        return float(np.percentile(x, q))
    virtual = (n - 1) * (q / 100)
    lo = int(np.floor(virtual))
    hi = min(lo + 1, n - 1)
    part = np.partition(x, (lo, hi))
    a, b, t = float(part[lo]), float(part[hi]), virtual - lo
    return b - (b - a) * (1 - t) if t >= 0.5 else a + (b - a) * t


def _ball_bounds(k: Intrinsics, center_mm: np.ndarray, radius: float) -> tuple[int, int, int, int] | None:
    """Pixel bounds [u0, u1) x [v0, v1) that hold every ray through the ball of ``radius`` around
    ``center_mm`` (x/z and y/z over the ball's bounding box peak at its corners); None when the
    ball reaches the camera."""
    x, y, z = (float(v) for v in center_mm)
    if z - radius <= 0:
        return None
    zs = (z - radius, z + radius)
    us = [k.fx * (x + a) / b + k.cx for a in (-radius, radius) for b in zs]
    vs = [k.fy * (y + a) / b + k.cy for a in (-radius, radius) for b in zs]
    return int(np.floor(min(us))), int(np.ceil(max(us))) + 1, int(np.floor(min(vs))), int(np.ceil(max(vs))) + 1


def _ball_points(depth_mm: np.ndarray, k: Intrinsics, center_mm: np.ndarray, cube_mm: float) -> np.ndarray:
    """Camera-frame points (N, 3) mm of the cube's pixels within cube/3 of its centre (less forearm, fewer walls),
    in the cube window's row order; only the window's part that the ball can project to is read
    (a third of a fish's 430 x 430 px window at 1024 x 1024, the same points)."""
    box = cube_box(k, center_mm, cube_mm)
    h, w = depth_mm.shape
    u0, v0 = max(int(np.floor(box.u0)), 0), max(int(np.floor(box.v0)), 0)
    u1, v1 = min(int(np.ceil(box.u0 + box.size)), w), min(int(np.ceil(box.v0 + box.size)), h)
    ball = _ball_bounds(k, center_mm, cube_mm / 3)
    if ball is not None:
        u0, u1, v0, v1 = max(u0, ball[0]), min(u1, ball[1]), max(v0, ball[2]), min(v1, ball[3])
    win = depth_mm[v0:max(v1, v0), u0:max(u1, u0)]
    r, cz = cube_mm / 3, float(center_mm[2])
    # the ball's depth range, within the cube's: a pass in the frame's own dtype with a margin picks the
    # candidates, float64 decides on them alone (the same points as float64 throughout); flat indices
    # split by divmod are the same (v, u) as np.nonzero's, in less than half its time
    near = (win > np.float32(max(cz - r - 1e-3, 0.0))) & (win < np.float32(cz + r + 1e-3))
    v, u = np.divmod(np.flatnonzero(near), near.shape[1])
    z = win[near].astype(np.float64)
    keep = (z > 0) & (np.abs(z - cz) < r)
    v, u, z = v[keep], u[keep], z[keep]
    if len(v) < 10:
        return np.zeros((0, 3))
    x, y = (u + u0 - k.cx) * z / k.fx, (v + v0 - k.cy) * z / k.fy
    ball = (x - center_mm[0]) ** 2 + (y - center_mm[1]) ** 2 + (z - center_mm[2]) ** 2 < r * r
    return np.stack([x[ball], y[ball], z[ball]], 1)


def _dominant_plane(pts: np.ndarray) -> tuple[np.ndarray, float]:
    return fit_plane(pts[:: max(1, len(pts) // 800)], np.random.default_rng(0), iters=32)


def floor_plane(depth_mm: np.ndarray, k: Intrinsics, center_mm: np.ndarray, cube_mm: float,
                fit: Callable[[np.ndarray], tuple[np.ndarray, float]] | None = None) -> tuple[np.ndarray, float] | None:
    """The dominant plane (cage floor, tank bottom) around ``center_mm``: (normal, offset), or None.
    ``fit``: points (N, 3) -> plane in place of the RANSAC here (inference passes a faster equal one)."""
    pts = _ball_points(depth_mm, k, center_mm, cube_mm)
    return (fit or _dominant_plane)(pts) if len(pts) >= 10 else None


def gated_points(depth_mm: np.ndarray, k: Intrinsics, center_mm: np.ndarray, cube_mm: float,
                 gate_mm: float, floor: tuple[float, float] | None = None,
                 fit: Callable[[np.ndarray], tuple[np.ndarray, float]] | None = None) -> np.ndarray:
    """Camera-frame points (N, 3) mm of the object in the cube around ``center_mm`` (``fit``: see
    :func:`floor_plane`).

    ``floor`` None: depth within the cube and within ``gate_mm`` of the nearest such pixel (2nd
    percentile; the hand is the nearest thing). ``floor`` (lo, hi): the dominant plane (cage floor,
    tank bottom) is fitted and the points between lo and hi mm above it are kept.
    """
    pts = _ball_points(depth_mm, k, center_mm, cube_mm)
    if len(pts) < 10:
        return pts
    if floor is None:
        near = percentile(pts[:, 2], 2)
        return pts[pts[:, 2] <= near + (gate_mm if gate_mm > 0 else cube_mm / 2)]
    n, d = (fit or _dominant_plane)(pts)
    height = pts @ n - d
    return pts[(height > floor[0]) & (height < floor[1])]


def refine_center(depth_mm: np.ndarray, k: Intrinsics, center_mm: np.ndarray, cube_mm: float,
                  gate_mm: float, floor: tuple[float, float] | None = None, iters: int = 2,
                  fit: Callable[[np.ndarray], tuple[np.ndarray, float]] | None = None) -> np.ndarray | None:
    """Centre of mass of the object's points in the cube, iterated; None when the cube is empty."""
    c = np.asarray(center_mm, dtype=np.float64)
    for i in range(iters):
        pts = gated_points(depth_mm, k, c, cube_mm, gate_mm, floor, fit)
        if len(pts) < 10:
            return None if i == 0 else c
        c = pts.mean(0)
    return c


def crop_normalized(depth_mm: np.ndarray, k: Intrinsics, center_mm: np.ndarray, cube_mm: float,
                    out_px: int, plane: tuple[np.ndarray, float] | None = None,
                    max_height: float | None = None) -> tuple[np.ndarray, Intrinsics]:
    """The cube around ``center_mm`` as an ``out_px`` square image in [-1, 1], with its intrinsics.

    With a floor ``plane`` and ``max_height`` (mm), pixels higher above the floor than the object
    can be (cage walls, tank sides) become background: the network never sees a wall as a body."""
    box = cube_box(k, center_mm, cube_mm)
    frame = depth_mm if depth_mm.dtype in (np.uint16, np.float32) else np.asarray(depth_mm, np.float32)
    crop = crop_from_frame(frame, k, box, out_px).astype(np.float32, copy=False)  # nearest: uint16 frames are not converted
    kc = crop_intrinsics(k, box, out_px)
    if plane is not None and max_height is not None:
        n, d = plane
        u = np.arange(out_px, dtype=np.float64)  # a row and a column, broadcast: the same sums per pixel
        height = (n[0] * (u[None, :] - kc.cx) / kc.fx + n[1] * (u[:, None] - kc.cy) / kc.fy + n[2]) * crop.astype(np.float64) - d
        crop = np.where(height > max_height, 0, crop)
    half = cube_mm / 2
    img = np.where(crop > 0, np.clip((crop - center_mm[2]) / half, -1, 1), 1).astype(np.float32)
    return img, kc


def object_crop(depth_mm: np.ndarray, k: Intrinsics, center_mm: np.ndarray, cube_mm: float, out_px: int,
                floor: tuple[float, float] | None,
                fit: Callable[[np.ndarray], tuple[np.ndarray, float]] | None = None,
                plane: tuple[np.ndarray, float] | None = None) -> np.ndarray:
    """The network input at a refined centre: with a floor band, walls above it are removed
    (``plane``: a floor already fitted, in place of fitting one around the centre)."""
    if plane is None and floor is not None:
        plane = floor_plane(depth_mm, k, center_mm, cube_mm, fit)
    return crop_normalized(depth_mm, k, center_mm, cube_mm, out_px, plane, None if floor is None else floor[1])[0]


def normalize_joints(joints_mm: np.ndarray, center_mm: np.ndarray, cube_mm: float) -> np.ndarray:
    """(..., T, 3) mm -> cube units: (joints - centre) / (cube / 2)."""
    return (joints_mm - center_mm[..., None, :]) / (cube_mm / 2)


def denormalize_joints(joints: np.ndarray, center_mm: np.ndarray, cube_mm: float) -> np.ndarray:
    """Inverse of :func:`normalize_joints`."""
    return joints * (cube_mm / 2) + center_mm[..., None, :]
