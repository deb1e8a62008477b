"""Find the object in one full depth frame, or say why it is not there.

Top view (mouse, fish), on a subsampled frame, in float32: floor-like planes are fitted once
(:func:`floor_planes`: the arena's floor, the table under it, the lab floor under a raised maze) and
tried in turn, the likeliest first. Above a plane (plus its relief: a bowl's or slope's rise), the
object is a blob of up-facing surface between the floor and the skeleton's reach above it
(:mod:`infer.reach`, no tuned band), cut from what it touches at depth edges, whose area, length,
width and rounded heights the skeleton allows and whose rim is mostly arena floor (:func:`judge`);
the most body-like such blob wins. Wall tops are too long, too thin or too high; tables too large;
boxes flat; things outside the arena stand on floor outside its walls; an empty arena has no such
blob. With a background (a per-pixel median of the recording, :func:`build_background`), heights
are taken above it and only what is nearer than it by more than the sensor's noise counts.
Front view (hand): the largest blob of the nearest depth layer that is not a whole desk or wall.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from infer.reach import Reach, reach
from skeletons import Skeleton
from synth.camera import Intrinsics

DEPTH_RANGE_MM = (150.0, 4000.0)
GRID_PX = 320  # frames are subsampled to about this many pixels across for detection (256 put the fish's 1024 x 1024
# frames at stride 4 and cost 0.6 of the time, but lost 4 of its 116 sequence frames found with a background: its body
# is a few cells wide there)
FACING_DEG = 70.0  # an object's surface is within this of facing up (a wall's face is at 90)
RING_FLOOR = 0.2  # least fraction of a blob's rim that is arena floor
AREA_SLACK = (0.2, 1.6)  # a blob's area may be this times the skeleton's (occluded, partly out of view; noise)
WIDTH_SLACK = 0.5  # ... its width at least this times the skeleton's narrowest
LENGTH_SLACK = 1.15  # ... its length at most this times the skeleton's longest
FLAT = 0.4  # a blob's heights span at least this times the body's thickness (5th to 95th percentile)
FRONT_LAYERS = 4  # front view: depth layers tried, nearest first
FRONT_AREA = 4.0  # ... a layer's blob larger than this times the object's largest area is not it (nor its arm)
MIN_PX = 6  # grid pixels of the smallest blob worth measuring
MAX_FLOORS = 3  # floor planes tried in turn, the likeliest first (floor_planes)
FLOOR_AREA = 8.0  # an arena's floor covers at least this many times the object's largest area
RELIEF_MM = 60.0  # a floor may rise this far above its plane (bowls, slopes; see relief())
Plane = tuple[np.ndarray, float]  # unit normal n towards the camera, offset d: n . x = d (mm)


@dataclass(frozen=True)
class Target:
    """What detection looks for: the camera's ``view`` ("top" or "front"), the crop cube (mm), the
    nearest-layer depth ``gate_mm`` (front view; 0: half the cube) and the skeleton's size range."""

    view: str
    cube_mm: float
    gate_mm: float
    reach: Reach

    @classmethod
    def of(cls, skel: Skeleton, cube_mm: float, gate_mm: float = 0.0, view: str | None = None) -> Target:
        r = reach(skel, view)
        return cls(r.view, float(cube_mm), float(gate_mm), r)


@dataclass(frozen=True)
class Detection:
    """The object's centre (3,) mm in the camera frame, or None with ``reason``; the floor plane
    when one was fitted; the blob's size on the detection grid."""

    center: np.ndarray | None
    reason: str = ""
    plane: Plane | None = None
    pixels: int = 0
    score: float = 0.0  # how body-like the blob is (top view, see judge()), in [0, 1]
    vouched: bool = False  # a verifier judged this centre (infer.verify): the start the run's re-centring was chosen for
    provisional: bool = False  # the verifier refused it; its estimate stands only where the pose fits (infer.provisional)

    @property
    def found(self) -> bool:
        return self.center is not None


@dataclass(frozen=True)
class Grid:
    """A frame subsampled by ``stride``: depth (h, w) mm float32, its intrinsics, points (h, w, 3) mm,
    valid depth (h, w) and the floor's noise margin at each pixel's depth (h, w) mm."""

    depth: np.ndarray
    k: Intrinsics
    stride: int
    pts: np.ndarray
    valid: np.ndarray
    margin: np.ndarray

    @cached_property
    def normals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit surface normals, 3 x (h, w) (:func:`surface_normals`), made once per grid."""
        return surface_normals(self.depth, self.k)

    @cached_property
    def edges(self) -> np.ndarray:
        """:func:`behind_edges` (h, w), made once per grid."""
        return behind_edges(self)


def make_grid(depth_mm: np.ndarray, k: Intrinsics, stride: int | None = None) -> Grid:
    """Every ``stride``-th pixel (default: about :data:`GRID_PX` across) as camera-frame points."""
    s = stride or max(1, round(max(depth_mm.shape) / GRID_PX))
    d = np.ascontiguousarray(depth_mm[::s, ::s], dtype=np.float32)
    h, w = d.shape
    ks = Intrinsics(k.fx / s, k.fy / s, k.cx / s, k.cy / s, w, h)
    x = ((np.arange(w, dtype=np.float32) - ks.cx) / ks.fx)[None, :]
    y = ((np.arange(h, dtype=np.float32) - ks.cy) / ks.fy)[:, None]
    pts = np.stack([x * d, y * d, d], -1)
    valid = (d > DEPTH_RANGE_MM[0]) & (d < DEPTH_RANGE_MM[1])
    return Grid(d, ks, s, pts, valid, floor_margin(d))


def noise_mm(z_mm: np.ndarray) -> np.ndarray:
    """Depth noise scale (mm) at depth z (mm): structured light's axial sigma (Nguyen et al. 2012)
    plus the Kinect's disparity step z^2 / (8 f b); time-of-flight and stereo are within it at 0.5-1 m."""
    z = np.asarray(z_mm, np.float32) / 1000
    return 1000 * (0.0012 + 0.0019 * np.maximum(z - 0.4, 0) ** 2) + 1000 * z**2 / (8 * 580 * 0.075)


def floor_margin(z_mm: np.ndarray | float) -> np.ndarray:
    """Heights (mm) within which a pixel is floor at depth z: 3 sigma + a quantisation step + 1."""
    return 3 * noise_mm(z_mm) + 1.0


def cross_rows(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross products (N, 3) of (N, 3) arrays, written out as np.cross computes them (the
    same bits) without its axis handling: 5.4 against 15 us for RANSAC's few dozen tries."""
    n = np.empty_like(u)
    n[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    n[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    n[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return n


def fit_plane(triples: np.ndarray, points: np.ndarray, tol: float, max_tilt_deg: float = 45.0) -> Plane | None:
    """RANSAC: of the planes through point triples (I, 3, 3) mm whose normal (towards the camera)
    is within ``max_tilt_deg`` of the optical axis (a floor seen from above, not a wall's face), the
    one with most of ``points`` (N, 3) within ``tol``, refitted twice by least squares to them."""
    n = cross_rows(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norm = np.linalg.norm(n, axis=1)
    n = n / np.maximum(norm, 1e-9)[:, None] * np.where(n[:, 2] > 0, -1, 1)[:, None]
    ok = (norm > 1e-6) & (-n[:, 2] > np.cos(np.radians(max_tilt_deg)))
    if not ok.any():
        return None
    d = (n * triples[:, 0]).sum(1)
    dist = points @ n.T  # in place: the same figures without two more (N, I) arrays
    dist -= d
    best = int(np.argmax(np.where(ok, np.count_nonzero(np.abs(dist, out=dist) < tol, axis=0), -1)))
    normal, offset = n[best].astype(np.float64), float(d[best])
    for _ in range(2):
        inl = points[np.abs(points @ normal - offset) < tol].astype(np.float64)
        if len(inl) < 3:
            break
        c = inl.mean(0)
        normal = np.linalg.svd(inl - c, full_matrices=False)[2][-1]
        normal = normal * (-1 if normal[2] > 0 else 1)
        offset = float(normal @ c)
    return normal, offset


def local_triples(g: Grid, bases: np.ndarray, where: np.ndarray, rng: np.random.Generator, n: int,
                  radius: int) -> np.ndarray:
    """Point triples (m <= n, 3, 3): a random one of the flat pixel indices ``bases`` and two pixels
    of ``where`` (h, w) within ``radius`` grid pixels of it, so that all three lie on one surface
    even where the floor is a small part of the view."""
    h, w = where.shape
    v, u = np.divmod(bases[rng.integers(0, len(bases), n)], w)
    vv = np.clip(v[:, None] + rng.integers(-radius, radius + 1, (n, 2)), 0, h - 1)
    uu = np.clip(u[:, None] + rng.integers(-radius, radius + 1, (n, 2)), 0, w - 1)
    keep = where[vv, uu].all(1)
    return np.stack([g.pts[v, u], g.pts[vv[:, 0], uu[:, 0]], g.pts[vv[:, 1], uu[:, 1]]], 1)[keep]


def floor_planes(g: Grid, rng: np.random.Generator, mask: np.ndarray | None = None, min_area: float = 0.0,
                 planes: int = 4) -> list[Plane]:
    """Up to ``planes`` floor-like planes of a grid's valid (and ``mask``) points, the likeliest
    arena floor first. Planes are found in turn (RANSAC on nearby triples and a few across the frame,
    counted on 2000 random points, each plane's inliers then set aside); those covering ``min_area``
    mm^2 come first, those whose points lie nearest the image centre first (labs centre the camera
    on the arena: the table under it rings it, the lab floor under a raised maze lies between its
    arms, a side table is off to one side), then the smaller ones, largest first."""
    where = g.valid if mask is None else g.valid & mask
    idx = rng.integers(0, where.size, 2000)
    idx = idx[where.reshape(-1)[idx]]
    if len(idx) < 50:
        return []
    flat = g.pts.reshape(-1, 3)[idx]
    tol = float(np.median(g.margin.reshape(-1)[idx]))
    px_mm2 = flat[:, 2].astype(np.float64) ** 2 / (g.k.fx * g.k.fy) * where.size / 2000  # mm^2 a sample stands for
    v, u = np.divmod(idx, where.shape[1])
    central = np.exp(-((u - where.shape[1] / 2) ** 2 + (v - where.shape[0] / 2) ** 2) / (0.25 * np.hypot(*where.shape)) ** 2)
    rest, found = np.ones(len(flat), bool), []
    for _ in range(planes):
        if rest.sum() < max(50, 0.05 * len(flat)):
            break
        wide = flat[rest][rng.integers(0, rest.sum(), (16, 3))]
        triples = np.concatenate([local_triples(g, idx[rest], where, rng, 64, max(2, min(where.shape) // 16)), wide])
        plane = fit_plane(triples, flat[rest], tol)
        if plane is None:
            break
        near = rest & (np.abs(flat @ plane[0] - plane[1]) < tol)
        found.append((plane, float(px_mm2[near].sum()), float(central[near].mean()) if near.any() else 0.0))
        rest &= ~near
    big = sorted((f for f in found if f[1] >= min_area), key=lambda f: -f[2])
    return [f[0] for f in big] + [f[0] for f in sorted(found, key=lambda f: -f[1]) if f[1] < min_area]


def floor_plane(g: Grid, rng: np.random.Generator, mask: np.ndarray | None = None, min_area: float = 0.0) -> Plane | None:
    """The likeliest arena floor of :func:`floor_planes`, or None."""
    planes = floor_planes(g, rng, mask, min_area)
    return planes[0] if planes else None


def relief(h: np.ndarray, size_px: int, cap: float) -> np.ndarray:
    """How far the floor rises above its plane under each pixel (h, w) mm, from the heights ``h``:
    their morphological opening over ``size_px`` squares (bumps narrower than that, the object and
    wall tops, fall out; a bowl's or a slope's rise stays), clipped to [0, ``cap``] (what lies below
    the plane, a lab floor under a raised maze, is not floor; a table beside the arena stays high)."""
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (size_px, size_px))
    return np.clip(cv2.morphologyEx(np.clip(h, 0, None), cv2.MORPH_OPEN, k), 0, cap)


def heights(g: Grid, plane: Plane) -> np.ndarray:
    """Height (h, w) mm of each grid point above the plane (towards the camera); 0 where invalid."""
    n, d = plane
    return np.where(g.valid, g.pts @ n.astype(np.float32) - np.float32(d), 0).astype(np.float32)


def surface_normals(depth: np.ndarray, k: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit surface normals (x, y, z components, each (h, w)) from depth (h, w) alone: the normal of the back-projected
    points P = z r, r = ((u - cx) / fx, (v - cy) / fy, 1), with np.gradient's tangents
    P_u = z_u r + a e_x / fx (a: the mean depth of the two pixels differenced) and P_v alike, is
    (-fx b z_u, -fy a z_v, fx b z_u r_x + fy a z_v r_y + a b): np.cross of np.gradient of the
    points, without building them."""
    z = depth.astype(np.float32)
    zv, zu = np.gradient(z)
    a, b = _pair_mean(z, 1), _pair_mean(z, 0)
    h, w = z.shape
    rx = ((np.arange(w, dtype=np.float32) - k.cx) / k.fx)[None, :]
    ry = ((np.arange(h, dtype=np.float32) - k.cy) / k.fy)[:, None]
    nx, ny = -k.fx * b * zu, -k.fy * a * zv
    nz = -(nx * rx + ny * ry) + a * b
    inv = 1 / np.maximum(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-9)
    return nx * inv, ny * inv, nz * inv


def tilt_cos(depth: np.ndarray, k: Intrinsics, normal: np.ndarray) -> np.ndarray:
    """|cos| (h, w) of the angle between each pixel's surface normal (:func:`surface_normals`) and unit ``normal``."""
    return _cos(surface_normals(depth, k), normal)


def _cos(normals: tuple[np.ndarray, np.ndarray, np.ndarray], normal: np.ndarray) -> np.ndarray:
    nx, ny, nz = normals
    return np.abs(nx * np.float32(normal[0]) + ny * np.float32(normal[1]) + nz * np.float32(normal[2]))


def _pair_mean(z: np.ndarray, axis: int) -> np.ndarray:
    """The mean of the two samples np.gradient differences along ``axis`` (one-sided at the ends:
    the neighbour's own value, as P[1] - P[0] = (z1 - z0) r0 + z1 e / f)."""
    zt = np.moveaxis(z, axis, 0)
    out = np.empty_like(zt)
    out[1:-1] = (zt[2:] + zt[:-2]) / 2
    out[0], out[-1] = zt[1], zt[-2]
    return np.moveaxis(out, 0, axis)


def facing(g: Grid, normal: np.ndarray, where: np.ndarray, max_deg: float = FACING_DEG) -> np.ndarray:
    """The pixels of ``where`` (h, w) whose surface is within ``max_deg`` of facing along ``normal``
    (:func:`tilt_cos`): an animal's back or a rearing head, not a wall's face. A pixel beside a
    hole is kept (its tangents are unknown)."""
    keep = _cos(g.normals, normal) > np.cos(np.radians(max_deg))
    inner = g.valid.copy()
    inner[:, 1:-1] &= g.valid[:, :-2] & g.valid[:, 2:]
    inner[1:-1] &= g.valid[:-2] & g.valid[2:]
    return where & (keep | ~inner)


def label(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """8-connected components of ``mask``: labels (h, w) int32 (0: none) and cv2's stats (n, 5)."""
    return cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)[1:3]


def largest(stats: np.ndarray, min_px: int, limit: int = 8) -> list[int]:
    """The labels of the ``limit`` largest components of at least ``min_px`` pixels."""
    areas = stats[:, cv2.CC_STAT_AREA]
    return [int(i) for i in 1 + np.argsort(-areas[1:]) if areas[i] >= min_px][:limit]


def with_satellites(labels: np.ndarray, stats: np.ndarray, main: int, radius_px: float) -> np.ndarray:
    """Component ``main`` and the smaller components within ``radius_px`` of it (a head parted
    from the body by a dip below the band, an ear, a paw) as one mask (h, w)."""
    areas = stats[:, cv2.CC_STAT_AREA]
    mask = labels == main
    r = max(1, int(round(radius_px)))
    near = cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))).astype(bool)
    ids = np.unique(labels[near])
    ids = ids[(ids > 0) & (ids != main) & (areas[ids] < areas[main])]
    return mask | np.isin(labels, ids) if len(ids) else mask


def span(x: np.ndarray, lo: float, hi: float) -> float:
    """x's ``hi`` minus its ``lo`` quantile (nearest rank, by np.partition: np.percentile's sort is
    the detector's slowest step on a big blob)."""
    n = len(x)
    i, j = int(lo * (n - 1)), int(np.ceil(hi * (n - 1)))
    part = np.partition(x, (i, j))
    return float(part[j] - part[i])


def extents(pts: np.ndarray, normal: np.ndarray) -> tuple[float, float]:
    """(length, width) mm of points (N, 3) in the plane perpendicular to ``normal``: 1st-99th
    percentile spans along and across their principal axis."""
    a = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    uv = pts.astype(np.float64) @ np.stack([a, np.cross(normal, a)], 1)
    uv -= uv.mean(0)
    axes = np.linalg.eigh(np.cov(uv.T) + 1e-9 * np.eye(2))[1][:, ::-1]
    proj = uv @ axes
    return span(proj[:, 0], 0.01, 0.99), span(proj[:, 1], 0.01, 0.99)


def judge(g: Grid, mask: np.ndarray, box: tuple[slice, slice], normal: np.ndarray, floor: np.ndarray,
          r: Reach, h: np.ndarray, uncut: np.ndarray) -> tuple[str, float]:
    """(why the blob ``mask`` (h, w), within ``box`` (rows, cols), cannot be an object of size range
    ``r`` standing on ``floor`` (h, w), '' when it can; how body-like it is, in [0, 1]): its footprint
    area ((z / fx)(z / fy) per pixel), length and width across the floor normal, the spread of its
    heights ``h`` (h, w) over it and the pixels of the height band ``uncut`` (h, w) beside it (its
    steep sides: a body is rounded, a box top or a shelf flat with sides the camera barely sees),
    and the share of its rim
    that is floor; measured in that order, each only when the ones before pass. The score is the
    rim's floor share times the spread's share of the body's thickness and the area's of the
    body's smallest (each at most 1): a part of a body scores less than all of it."""
    m = mask[box]
    pts = g.pts[box][m]
    area = float((pts[:, 2].astype(np.float64) ** 2).sum()) / (g.k.fx * g.k.fy)
    if area < AREA_SLACK[0] * r.area[0]:
        return f"{area:.0f} mm^2 is smaller than the object can be ({AREA_SLACK[0] * r.area[0]:.0f})", 0.0
    if area > AREA_SLACK[1] * r.area[1]:
        return f"{area:.0f} mm^2 is larger than the object can be ({AREA_SLACK[1] * r.area[1]:.0f})", 0.0
    length, width = extents(pts, normal)
    if length > LENGTH_SLACK * r.length:
        return f"{length:.0f} mm long, longer than the object can be ({LENGTH_SLACK * r.length:.0f})", 0.0
    if width < WIDTH_SLACK * r.width:
        return f"{width:.0f} mm wide, thinner than the object can be ({WIDTH_SLACK * r.width:.0f})", 0.0
    rim = cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    spread = span(h[box][m | (rim & uncut[box])], 0.05, 0.95)
    if spread < FLAT * r.thickness:
        return f"flat ({spread:.0f} mm from low to high, a body {FLAT * r.thickness:.0f}+): a box top, not a body", 0.0
    rim &= ~m & g.valid[box]
    share = float((rim & floor[box]).sum()) / max(int(rim.sum()), 1)
    if share < RING_FLOOR:
        return f"{100 * share:.0f}% of its rim is arena floor (not standing on it)", 0.0
    return "", share * min(1.0, spread / r.thickness) * min(1.0, area / r.area[0])


def around(stats: np.ndarray, i: int, shape: tuple[int, int], pad: int = 3) -> tuple[slice, slice]:
    """Component ``i``'s bounding box from cv2's stats, ``pad`` pixels wider, clipped to ``shape``."""
    x, y, w, h = (int(stats[i, j]) for j in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
    return slice(max(y - pad, 0), min(y + h + pad, shape[0])), slice(max(x - pad, 0), min(x + w + pad, shape[1]))


def arena_floor(g: Grid, h: np.ndarray, share: float = 0.05) -> np.ndarray:
    """The arena floor's pixels (h, w): within the noise margin of the plane, in connected regions of
    at least ``share`` of the largest (walls split a floor; specks of noise are not floor); of
    those, the ones enclosed in the view (not touching its border) when there are any: walls part
    an arena's floor from the same floor outside it."""
    labels, stats = cv2.connectedComponentsWithStats((g.valid & (np.abs(h) < g.margin)).astype(np.uint8), connectivity=8)[1:3]
    area = stats[:, cv2.CC_STAT_AREA]
    if len(area) <= 1:
        return np.zeros(h.shape, bool)
    keep = area >= share * area[1:].max()
    keep[0] = False
    x, y, w, hh = (stats[:, i] for i in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
    inner = keep & (x > 0) & (y > 0) & (x + w < h.shape[1]) & (y + hh < h.shape[0])
    return (inner if inner.any() else keep)[labels]


def foreground(g: Grid, background: Grid) -> np.ndarray:
    """Pixels (h, w) nearer than the background by more than the noise margin at its depth."""
    return g.valid & background.valid & (background.depth - g.depth > background.margin)


def _centre(g: Grid, mask: np.ndarray, inward: np.ndarray, depth: float) -> np.ndarray:
    """The keypoint centroid under a blob: its points' mean moved ``depth`` mm (how deep the
    skeleton's keypoints lie under the surface the camera sees) along unit ``inward``."""
    return g.pts[mask].astype(np.float64).mean(0) + depth * inward


def top_masks(g: Grid, t: Target, plane: Plane) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Heights (h, w) mm above the floor (its plane plus its relief), the candidate pixels (h, w)
    (in the object's height band and facing up; cut at depth edges), the arena
    floor's pixels (h, w) and all pixels in the height band (h, w)."""
    h = heights(g, plane)
    size = max(t.reach.length / 3, 2.5 * t.reach.width) * g.k.fx / abs(plane[1])  # the floor's distance
    h = h - relief(h, max(3, int(round(size))), RELIEF_MM)
    lo, hi = t.reach.band(0.0)
    inband = g.valid & (h > lo + g.margin) & (h < hi + g.margin)
    band = facing(g, plane[0], inband)
    return h, band & ~g.edges, arena_floor(g, h), inband


def behind_edges(g: Grid) -> np.ndarray:
    """Pixels (h, w) with a 4-neighbour nearer by more than a smooth surface's step at 60 degrees
    plus noise: the far side of a depth edge, cut so that a body touching bedding, a wall or another
    raised thing stays a blob of its own."""
    d = np.where(g.valid, g.depth, np.inf)
    jump = np.tan(np.radians(60)) * g.depth / g.k.fx + g.margin  # grid spacing is z / fx
    near = np.zeros(d.shape, bool)
    near[:, 1:] |= d[:, :-1] < d[:, 1:] - jump[:, 1:]
    near[:, :-1] |= d[:, 1:] < d[:, :-1] - jump[:, :-1]
    near[1:] |= d[:-1] < d[1:] - jump[1:]
    near[:-1] |= d[1:] < d[:-1] - jump[:-1]
    return near


def detect_top(g: Grid, t: Target, plane: Plane) -> Detection:
    """The object standing on the floor ``plane``, seen from above (see the module's docstring)."""
    h, band, floor, inband = top_masks(g, t, plane)
    lo, hi = t.reach.band(0.0)
    det = choose(g, t, h, band, floor, inband, plane[0], -plane[0])
    if det.found or det.reason:
        return Detection(det.center, det.reason, plane, det.pixels, det.score)
    return Detection(None, f"nothing {lo:.0f}-{hi:.0f} mm above the floor (plus noise)", plane)


def detect_moved(g: Grid, t: Target, bg: Grid, plane: Plane | None = None) -> Detection:
    """The object where the frame is nearer than the background (top view): heights are taken above
    the background's surface (floor, bedding or a maze arm alike), the rim must be background."""
    h = np.where(g.valid & bg.valid, bg.depth - g.depth, 0).astype(np.float32)
    lo, hi = t.reach.band(0.0)
    inband = foreground(g, bg) & (h < hi + g.margin)
    band = inband & ~g.edges
    still = g.valid & bg.valid & (np.abs(h) < g.margin)
    ray = g.pts[band].mean(0) if band.any() else np.array([0, 0, 1.0])
    inward = ray / np.linalg.norm(ray)
    det = choose(g, t, h, band, still, inband, -inward, inward)
    if det.found or det.reason:
        return Detection(det.center, det.reason, plane, det.pixels, det.score)
    return Detection(None, "nothing nearer than the background (by more than the noise)", plane)


def choose(g: Grid, t: Target, h: np.ndarray, band: np.ndarray, floor: np.ndarray, inband: np.ndarray,
           up: np.ndarray, inward: np.ndarray) -> Detection:
    """The most body-like blob of ``band`` (see :func:`judge`; heights ``h``, ``floor`` and ``inband``
    (h, w), ``up`` the floor normal); centre pushed along ``inward``. Not found: the reasons, or ''
    when there was no blob at all."""
    labels, stats = label(band)
    why, best = [], (0.0, None)
    for i in largest(stats, MIN_PX):
        box = around(stats, i, band.shape)
        mask = labels == i
        reason, score = judge(g, mask, box, up, floor, t.reach, h, inband)
        if reason:
            why.append(reason)
        elif score > best[0]:
            best = (score, (i, box, mask))
    if best[1] is None:
        return Detection(None, f"{len(why)} blobs, none the object's size: " + "; ".join(why[:3]) if why else "")
    i, box, mask = best[1]
    whole = with_satellites(labels, stats, i, t.reach.girth * g.k.fx / float(np.median(g.depth[box][mask[box]])))
    if whole.sum() > mask.sum() and not judge(g, whole, (slice(None), slice(None)), up, floor, t.reach, h, inband)[0]:
        mask = whole
    return Detection(_centre(g, mask, inward, t.reach.depth), pixels=int(mask.sum()), score=best[0])


def detect_front(g: Grid, t: Target, fg: np.ndarray | None = None) -> Detection:
    """The largest blob of the nearest depth layer (``t.gate_mm`` deep; 0: half the cube), the hand
    and its forearm; a blob far larger than the object and its arm can be (the near edge of a desk,
    a wall) is set aside and the next layer tried, :data:`FRONT_LAYERS` at most."""
    left = g.valid if fg is None else g.valid & fg
    if left.sum() < MIN_PX:
        return Detection(None, "nothing nearer than the background" if fg is not None else _no_depth())
    gate, why = t.gate_mm if t.gate_mm > 0 else t.cube_mm / 2, []
    for _ in range(FRONT_LAYERS):
        if left.sum() < MIN_PX:
            break
        near = np.percentile(g.depth[left], 1)
        labels, stats = label(left & (g.depth <= near + gate))
        top = largest(stats, MIN_PX, limit=1)
        if not top:
            why.append(f"the layer at {near:.0f} mm is specks only")
            break
        mask = labels == top[0]
        z = g.depth[mask].astype(np.float64)
        area = float((z * z).sum()) / (g.k.fx * g.k.fy)
        if area <= FRONT_AREA * t.reach.area[1]:
            ray = g.pts[mask].astype(np.float64).mean(0)
            return Detection(_centre(g, mask, ray / np.linalg.norm(ray), t.reach.depth), pixels=int(mask.sum()))
        why.append(f"the layer at {near:.0f} mm is a {area:.0f} mm^2 surface, larger than the object and its arm")
        left = left & ~mask
    return Detection(None, "; ".join(why))


def _no_depth() -> str:
    return f"no object within {DEPTH_RANGE_MM[0]:.0f}-{DEPTH_RANGE_MM[1]:.0f} mm"


def detect(depth_mm: np.ndarray, k: Intrinsics, t: Target, background: np.ndarray | Grid | None = None,
           plane: Plane | None = None, rng: np.random.Generator | None = None) -> Detection:
    """The object's centre in a full frame (H, W) mm, or not found with a reason. ``background``:
    (H, W) mm of the same camera (:func:`build_background`) or its grid (then only what is nearer
    than it counts); ``plane``: a floor already fitted (top view; with a background it is only
    passed on), else the frame's are fitted here once (:func:`floor_planes`)."""
    g = make_grid(depth_mm, k)
    if g.valid.sum() < MIN_PX:
        return Detection(None, _no_depth())
    if isinstance(background, np.ndarray) and background.shape != depth_mm.shape:
        raise ValueError(f"background: shape {background.shape}, expected the frame's {depth_mm.shape}")
    bg = background if isinstance(background, Grid) or background is None else make_grid(background, k, g.stride)
    if t.view == "front":
        return detect_front(g, t, None if bg is None else foreground(g, bg))
    if bg is not None:
        return detect_moved(g, t, bg, plane)
    planes = [plane] if plane is not None else floor_planes(g, rng or np.random.default_rng(0), None, FLOOR_AREA * t.reach.area[1])
    if not planes:
        return Detection(None, "no floor plane facing the camera (top view)")
    misses = []
    for p in planes[:MAX_FLOORS]:
        det = detect_top(g, t, p)
        if det.found:
            return det
        misses.append(det)
    return misses[0] if len(misses) == 1 else Detection(None, f"on none of {len(misses)} floor planes: {misses[0].reason}", planes[0])


def build_background(frames: np.ndarray | Iterable[np.ndarray], rows: int = 64, quantile: float = 0.5) -> np.ndarray:
    """Per-pixel median (H, W) float32 mm of frames (N, H, W) of one static camera, over the frames
    that have depth at that pixel (0 = hole; 0 where none has): what does not move. As depth-video
    rodent tools do, spread the frames over the recording so the animal is elsewhere in most.
    Exact (numpy's median of the non-zero values), sorted ``rows`` image rows at a time.
    ``quantile`` above 0.5: the farther surface wins wherever the object was away for more than
    1 - quantile of the frames (a mouse that sits still for most of a short clip)."""
    return depth_quantiles(frames, (quantile,), rows)[0]


def depth_quantiles(frames: np.ndarray | Iterable[np.ndarray], quantiles: Sequence[float], rows: int = 64) -> list[np.ndarray]:
    """Per-pixel quantiles (each (H, W) float32 mm) of the non-zero depths of frames (N, H, W), as
    numpy's linear interpolation between order statistics; one sort for all of them."""
    for q in quantiles:
        if not 0 <= q <= 1:
            raise ValueError(f"build_background: quantile={q}: expected a fraction in [0, 1]")
    stack = np.asarray(frames if isinstance(frames, np.ndarray) else np.stack(list(frames)))
    if stack.ndim != 3 or len(stack) == 0:
        raise ValueError(f"build_background: expected frames (N, H, W) with N >= 1, got shape {stack.shape}")
    if not (np.issubdtype(stack.dtype, np.integer) or np.issubdtype(stack.dtype, np.floating)):
        raise ValueError(f"build_background: expected depth in mm (uint16 or float), got dtype {stack.dtype}")
    n, h, w = stack.shape
    out = [np.zeros((h, w), np.float32) for _ in quantiles]
    for r in range(0, h, rows):
        block = np.sort(np.where(np.isfinite(stack[:, r : r + rows]), stack[:, r : r + rows], 0), axis=0)
        valid = (block > 0).sum(0)
        first = n - valid  # holes (0) sort first
        for q, o in zip(quantiles, out, strict=True):
            pos = q * np.maximum(valid - 1, 0)
            lo = np.take_along_axis(block, np.minimum(first + np.floor(pos).astype(int), n - 1)[None], 0)[0].astype(np.float64)
            hi = np.take_along_axis(block, np.minimum(first + np.ceil(pos).astype(int), n - 1)[None], 0)[0].astype(np.float64)
            o[r : r + rows] = np.where(valid > 0, lo + (pos - np.floor(pos)) * (hi - lo), 0)
    return out
