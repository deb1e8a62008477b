"""How large a skeleton can be, from its URDF and sidecar alone: the heights it can reach above the
floor, its longest extent, its girth and its projected area, over its joint limits and shape range.

Detection takes its height band and blob sizes from here instead of hand-tuned numbers: a rearing
mouse reaches higher than a fixed 60 mm band, and a wall top is longer than any mouse. Pure
functions; poses are drawn from a fixed seed, so the same skeleton gives the same figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import trimesh

from skeletons import Skeleton
from synth.sampling import link_offset_scale
from synth.settings import settings_for

POSES = 768  # joint configurations drawn within the limits (uniform, plus every joint at a limit)
AREA_POSES = 96  # of which this many also give shadow areas (rasterised, slower)
SUPPORT = 48  # a visual is its extreme points along this many directions


@dataclass(frozen=True)
class Reach:
    """A skeleton's size range in millimetres (areas in mm^2), over poses within the joint limits,
    the sidecar's scale range and bone-length jitter.

    height: the highest a visual point can be above the body's lowest point along its dorsal axis
      (the floor normal in synth; a curled-up or rearing pose reaches highest).
    lift: (lo, hi) gap between the lowest point and the floor (a fish swims above the tank bottom).
    length: the longest distance between two visual points (a longer blob is not the object).
    girth: the distance from the keypoint skeleton within which 90% of the visual surface lies.
    area: (lo, hi) area of the body's shadow along the view (top: dorsal axis; front: any direction).
    width: the narrowest the shadow can be (its extent across its principal axis), as seen from ``view``.
    depth: how far the keypoints lie beneath the body's surface facing the camera (home pose, mean).
    thickness: the body's extent along its dorsal axis at home, smallest shape (a flat blob is thinner).
    """

    height: float
    lift: tuple[float, float]
    length: float
    girth: float
    area: tuple[float, float]
    width: float
    depth: float
    thickness: float
    view: str

    def band(self, floor_mm: float) -> tuple[float, float]:
        """(lo, hi) heights above a floor plane where the object's surface can be; ``floor_mm`` is
        the floor's noise margin (a sensor's, not the skeleton's)."""
        return (self.lift[0] + floor_mm, self.lift[1] + self.height + floor_mm)


def _unit_points(kind: str) -> np.ndarray:
    """Points (P, 3) on a unit primitive as synth.scene draws it (box side 1, cylinder r 1 h 1 along z, sphere r 1)."""
    if kind == "box":
        return np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    phi = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    ring = np.stack([np.cos(phi), np.sin(phi)], 1)
    if kind == "cylinder":
        return np.concatenate([np.c_[ring, np.full(16, -0.5)], np.c_[ring, np.full(16, 0.5)]])
    return np.asarray(trimesh.creation.icosphere(subdivisions=1, radius=1.0).vertices)


def _geometry_points(skel: Skeleton, g) -> np.ndarray | None:
    if g.mesh is not None:
        mesh = trimesh.load(str(skel.urdf.mesh_files[g.mesh.filename]), force="mesh", process=False)
        scale = 1.0 if g.mesh.scale is None else np.broadcast_to(np.asarray(g.mesh.scale, float), 3)
        return np.asarray(mesh.convex_hull.vertices) * scale
    if g.box is not None:
        return _unit_points("box") * np.asarray(g.box.size, float)
    if g.cylinder is not None:
        return _unit_points("cylinder") * [g.cylinder.radius, g.cylinder.radius, g.cylinder.length]
    if g.sphere is not None:
        return _unit_points("sphere") * g.sphere.radius
    return None


def visual_points(skel: Skeleton) -> list[tuple[int, np.ndarray]]:
    """(link index, points (P, 4) homogeneous in the link frame, metres) of each visual: its hull's
    extreme points along :data:`SUPPORT` directions (extents within ~3% of the full hull's)."""
    index = {n: i for i, n in enumerate(skel.link_names)}
    out = []
    for link in skel.urdf.robot.links:
        for vis in link.visuals:
            pts = None if vis.geometry is None else _geometry_points(skel, vis.geometry)
            if pts is not None:
                pts = pts[np.unique(np.argmax(pts @ directions(SUPPORT).T, axis=0))]  # extreme points only
                origin = np.eye(4) if vis.origin is None else np.asarray(vis.origin, float)
                out.append((index[link.name], np.c_[pts, np.ones(len(pts))] @ origin.T))
    return out


def sample_poses(skel: Skeleton, n: int, rng: np.random.Generator) -> np.ndarray:
    """Joint values (n + 1, D): home, then half uniform within the limits, half with every joint at a limit."""
    lo, hi = np.maximum(skel.limits[:, 0].numpy(), -np.pi), np.minimum(skel.limits[:, 1].numpy(), np.pi)
    uniform = rng.uniform(lo, hi, (n // 2, len(lo)))
    corners = np.where(rng.random((n - n // 2, len(lo))) < 0.5, lo, hi)
    return np.concatenate([np.zeros((1, len(lo))), uniform, corners])


def posed_points(skel: Skeleton, q: np.ndarray, scale: float, bones: float = 1.0,
                 vis: list[tuple[int, np.ndarray]] | None = None) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Visual points (N, P, 3) and keypoints (N, T, 3), metres, root frame, at joint values q (N, D),
    scaled as synth poses a body (``scale`` on offsets and visuals, ``bones`` on every bone);
    and the number of points of each visual (``vis``: :func:`visual_points`, to reuse)."""
    offs = link_offset_scale(skel, np.full(len(q), scale), np.full((len(q), skel.num_keypoints), bones))
    with torch.no_grad():
        links = skel.fk_links_scaled(torch.tensor(q), torch.tensor(offs)).numpy()  # (N, L, 4, 4)
    grow = np.diag([scale, scale, scale, 1.0])
    vis = visual_points(skel) if vis is None else vis
    pts = np.concatenate([np.swapaxes(links[:, li, :3] @ (p @ grow).T, 1, 2) for li, p in vis], 1)
    return pts, links[:, skel.keypoint_link_index()][..., :3, 3], [len(p) for _, p in vis]


def directions(n: int) -> np.ndarray:
    """Unit vectors (n, 3) spread evenly over the sphere (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z, phi = 1 - 2 * i / n, np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def shadow(points: np.ndarray, sizes: list[int], normal: np.ndarray, cell: float) -> tuple[float, float]:
    """(area, width) of the union of the visuals' shadows along unit ``normal`` (m^2, m): each
    visual's points (consecutive blocks of ``points`` (P, 3), ``sizes``) projected, its convex hull
    rasterised at ``cell``; width is the extent across the shadow's principal axis."""
    a = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    uv = points @ np.stack([a, np.cross(normal, a)], 1)  # (P, 2)
    px = np.round((uv - uv.min(0)) / cell).astype(np.int32)
    canvas = np.zeros(tuple(px.max(0)[::-1] + 1), np.uint8)
    for block in np.split(px, np.cumsum(sizes)[:-1]):
        cv2.fillConvexPoly(canvas, cv2.convexHull(block), 1)
    filled = np.argwhere(canvas).astype(np.float64)
    minor = np.linalg.eigh(np.cov(filled.T))[1][:, 0]
    across = filled @ minor
    return float(len(filled)) * cell**2, float(across.max() - across.min() + 1) * cell


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (N,) of each point (N, 3) to the nearest of the segments a[s] -> b[s] (S, 3)."""
    ab = b - a
    t = np.clip(np.einsum("nsi,si->ns", points[:, None] - a, ab) / np.maximum((ab**2).sum(-1), 1e-12), 0, 1)
    near = a + t[..., None] * ab  # (N, S, 3)
    return np.linalg.norm(points[:, None] - near, axis=-1).min(1)


def skeleton_segments(parents: tuple[int, ...], keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bone segments (S, 3), (S, 3) from each keypoint's parent to it; a lone root is a point segment."""
    child = [t for t, p in enumerate(parents) if p >= 0] or [0]
    par = [max(parents[t], 0) for t in child]
    return keypoints[par], keypoints[child]


_CACHE: dict[tuple[str, str, str], Reach] = {}


def surface_depth(points: np.ndarray, keypoints: np.ndarray, radius: float) -> float:
    """Mean over keypoints (T, 3) of the highest visual point (P, 3) within ``radius`` of it across
    the z axis, minus its own z: how deep the keypoints lie under the surface seen from +z."""
    gaps = []
    for kp in keypoints:
        near = np.linalg.norm(points[:, :2] - kp[:2], axis=1) < radius
        if near.any():
            gaps.append(points[near, 2].max() - kp[2])
    return float(np.mean(gaps)) if gaps else 0.0


def _shadows(skel: Skeleton, q: np.ndarray, view: str, vis: list, cell: float) -> tuple[tuple[float, float], float]:
    """((smallest, largest) shadow area, narrowest width) over poses q at the smallest and largest shapes."""
    s = settings_for(skel)
    views = np.array([[0, 0, 1.0]]) if view == "top" else directions(6)[:3]  # front: +-n give one shadow
    got = []
    for scale, bones in ((min(s.scale), max(0.7, 1 - 3 * s.bone_jitter)), (max(s.scale), min(1.3, 1 + 3 * s.bone_jitter))):
        pts, _, sizes = posed_points(skel, q, scale, bones, vis)
        got += [shadow(p, sizes, n, cell) for p in pts for n in views]
    areas, widths = np.array(got).T
    return (float(areas.min()), float(areas.max())), float(widths.min())


def _reach(skel: Skeleton, view: str) -> Reach:
    s = settings_for(skel)
    q = sample_poses(skel, POSES, np.random.default_rng(0))
    vis = visual_points(skel)
    pts, _, _ = posed_points(skel, q, max(s.scale), min(1.3, 1 + 3 * s.bone_jitter), vis)
    height = float((pts[..., 2].max(1) - pts[..., 2].min(1)).max())
    proj = pts @ directions(64).T  # (N, P, 64)
    length = float((proj.max(1) - proj.min(1)).max() / np.cos(np.radians(12)))  # lattice spacing < 12 deg
    home_pts, home_kp, _ = posed_points(skel, q[:1], 1.0, 1.0, vis)
    girth = float(np.percentile(segment_distance(home_pts[0], *skeleton_segments(skel.parents, home_kp[0])), 90))
    depth = surface_depth(home_pts[0], home_kp[0], 0.5 * girth) * float(np.mean(s.scale))
    thickness = float(home_pts[0][:, 2].max() - home_pts[0][:, 2].min()) * min(s.scale)
    area, width = _shadows(skel, q[: AREA_POSES + 1], view, vis, max(length / 400, 1e-4))
    gap = s.background.floor_gap
    return Reach(1000 * height, (1000 * gap[0], 1000 * gap[1]), 1000 * length, 1000 * girth * max(s.scale),
                 (1e6 * area[0], 1e6 * area[1]), 1000 * width, 1000 * depth, 1000 * thickness, view)


def reach(skel: Skeleton, view: str | None = None) -> Reach:
    """The size range of ``skel`` (see :class:`Reach`), seen from its camera's view or ``view``
    ("top" or "front"); cached per skeleton."""
    v = view or settings_for(skel).camera.view
    if v not in ("top", "front"):
        raise ValueError(f"view {v!r}: expected 'top' or 'front'")
    key = (str(skel.urdf_path), skel.sha256(), v)
    if key not in _CACHE:
        _CACHE[key] = _reach(skel, v)
    return _CACHE[key]
