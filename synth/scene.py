"""Visual geometry of a skeleton and its background, posed per sample and rasterised to depth.

Visual matrices may carry scale (a unit sphere becomes an ellipsoid): only depth is rendered, so
normals never matter. Rendering runs on the EGL context that pyrender opens (synth/gl.py) through a
small depth-and-mask program of its own: one vertex upload, one draw per view and one read-back per
batch of views tiled into an atlas, with no multisampling (a depth camera has none); pyrender's own
``render`` spends most of a 128 x 128 frame on per-call overhead and a 4x multisampled buffer.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from skeletons import Skeleton, URDFError
from synth.camera import Intrinsics
from synth.rasterise import Rasteriser, projection

UNITS = ("box", "cylinder", "sphere", "dish", "round_dish", "ball", "bar")
# pyrender's camera looks down -z with y up; ours (OpenCV) looks down +z with y down.
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Visual:
    """One visual of a link: geometry in unit form and its fixed link-frame matrix (with scale)."""

    link: int
    mesh: trimesh.Trimesh
    local: np.ndarray  # (4, 4) link frame <- mesh frame, may include scale


@lru_cache(maxsize=64)
def _load_mesh(path: str) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds
        raise URDFError(f"{path}: cannot read mesh: {type(e).__name__}: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise URDFError(f"{path}: mesh has no triangles")
    return mesh


@lru_cache(maxsize=8)
def unit(kind: str) -> trimesh.Trimesh:
    """Unit primitives: box of side 1, cylinder of radius 1 and height 1 along z, sphere of radius 1;
    ``dish``: the surface z = (x^2 + y^2) / 2 over [-1, 1]^2; ``round_dish``: z = x^2 + y^2 over the
    unit disk (bowl-shaped floors); ``ball`` and ``bar``: coarse sphere and 6-sided cylinder for
    background clutter (bedding, gravel, grid bars, cables), cheap to rasterise."""
    if kind == "box":
        return trimesh.creation.box((1.0, 1.0, 1.0))
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=1.0, height=1.0, sections=20)
    if kind == "bar":
        return trimesh.creation.cylinder(radius=1.0, height=1.0, sections=6)
    if kind == "ball":
        return trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    if kind == "dish":
        g = np.linspace(-1, 1, 17)
        x, y = np.meshgrid(g, g)
        return _grid_mesh(np.stack([x, y, (x**2 + y**2) / 2], -1))
    if kind == "round_dish":
        r, a = np.meshgrid(np.linspace(1e-3, 1, 10), np.linspace(0, 2 * np.pi, 33))
        return _grid_mesh(np.stack([r * np.cos(a), r * np.sin(a), r**2], -1))
    if kind != "sphere":
        raise ValueError(f"unit shape {kind!r}: expected one of {', '.join(UNITS)}")
    return trimesh.creation.icosphere(subdivisions=2, radius=1.0)


def _grid_mesh(points: np.ndarray) -> trimesh.Trimesh:
    """A surface through a grid of points (R, C, 3): two triangles per cell."""
    rows, cols = points.shape[:2]
    i = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return trimesh.Trimesh(points.reshape(-1, 3), faces, process=False)


def _geometry(skel: Skeleton, geom) -> tuple[trimesh.Trimesh, np.ndarray] | None:
    if geom.mesh is not None:
        scale = np.ones(3) if geom.mesh.scale is None else np.broadcast_to(np.asarray(geom.mesh.scale, float), 3)
        return _load_mesh(str(skel.urdf.mesh_files[geom.mesh.filename])), np.diag([*scale, 1.0])
    if geom.box is not None:
        return unit("box"), np.diag([*np.asarray(geom.box.size, float), 1.0])
    if geom.cylinder is not None:
        r, h = float(geom.cylinder.radius), float(geom.cylinder.length)
        return unit("cylinder"), np.diag([r, r, h, 1.0])
    if geom.sphere is not None:
        r = float(geom.sphere.radius)
        return unit("sphere"), np.diag([r, r, r, 1.0])
    return None


def visuals(skel: Skeleton) -> list[Visual]:
    """All visuals of the skeleton's links, in link order."""
    index = {n: i for i, n in enumerate(skel.link_names)}
    out = []
    for link in skel.urdf.robot.links:
        for vis in link.visuals:
            got = None if vis.geometry is None else _geometry(skel, vis.geometry)
            if got is None:
                continue
            mesh, scale = got
            origin = np.eye(4) if vis.origin is None else np.asarray(vis.origin, float)
            out.append(Visual(index[link.name], mesh, origin @ scale))
    if not out:
        raise URDFError(f"{skel.urdf_path}: no visual geometry to render")
    return out


def in_frustum(mats: np.ndarray, k: Intrinsics, near: float = 0.05) -> np.ndarray:
    """(M,) bool: unit shapes (M, 4, 4) whose bounding sphere reaches into the view of ``k``.

    A unit shape's points are A p + t with every |p_i| <= 1, so |A p| <= sum of A's column norms."""
    c = mats[:, :3, 3]
    r = np.linalg.norm(mats[:, :3, :3], axis=1).sum(1)
    planes = np.array([[k.fx, 0, k.cx + 0.5], [-k.fx, 0, k.width - 0.5 - k.cx],
                       [0, k.fy, k.cy + 0.5], [0, -k.fy, k.height - 0.5 - k.cy]])
    planes /= np.linalg.norm(planes, axis=1, keepdims=True)
    return np.all(c @ planes.T >= -r[:, None], 1) & (c[:, 2] >= near - r)


class _Group:
    """Visuals sharing one mesh, transformed together: vertices (V, 3), faces (F, 3)."""

    def __init__(self, mesh: trimesh.Trimesh, members: list[int]):
        self.vertices = np.asarray(mesh.vertices, np.float64)
        self.vertices_t = np.ascontiguousarray(self.vertices.T)
        self.faces = np.asarray(mesh.faces, np.uint32)
        self.members = members

    def place(self, matrices: np.ndarray) -> np.ndarray:
        """(N, 4, 4) -> (N * V, 3) vertices."""
        rotated = np.matmul(matrices[:, :3, :3], self.vertices_t)  # (N, 3, V); matmul beats einsum here
        return (rotated.transpose(0, 2, 1) + matrices[:, None, :3, 3]).reshape(-1, 3)

    def faces_for(self, n: int, start: int) -> np.ndarray:
        return (self.faces[None] + (start + len(self.vertices) * np.arange(n, dtype=np.uint32))[:, None, None]).reshape(-1, 3)


class DepthScene:
    """The object's visuals and background shapes, merged into one vertex buffer per batch."""

    def __init__(self, skel: Skeleton):
        self.visuals = visuals(skel)
        groups: dict[int, tuple[trimesh.Trimesh, list[int]]] = {}
        for i, v in enumerate(self.visuals):
            groups.setdefault(id(v.mesh), (v.mesh, []))[1].append(i)
        self.groups = [_Group(m, idx) for m, idx in groups.values()]
        starts = np.cumsum([0] + [len(g.vertices) * len(g.members) for g in self.groups])
        self.object_faces = np.concatenate(
            [g.faces_for(len(g.members), int(s0)) for g, s0 in zip(self.groups, starts[:-1], strict=True)])
        self.background_groups = {k: _Group(unit(k), []) for k in UNITS}
        self.raster = Rasteriser()
        # Back faces may be skipped when every visual is a closed, outward-wound mesh placed without
        # mirroring (as the unit shapes are); a third-party mesh that is not keeps both sides.
        self.cull = all(v.mesh.is_watertight and v.mesh.is_winding_consistent and v.mesh.volume > 0
                        and np.linalg.det(v.local[:3, :3]) > 0 for v in self.visuals)

    def object_matrices(self, links: np.ndarray, scale: float) -> np.ndarray:
        """Camera-frame matrices (V, 4, 4) of the visuals from link poses (L, 4, 4) and global scale."""
        size = np.diag([scale, scale, scale, 1.0])
        return links[[v.link for v in self.visuals]] @ size @ np.stack([v.local for v in self.visuals])

    def object_vertices(self, objects: np.ndarray) -> np.ndarray:
        """All object vertices (N, 3) for visual matrices (V, 4, 4)."""
        return np.concatenate([g.place(objects[g.members]) for g in self.groups])

    def geometry(self, vertices: np.ndarray | None, background: dict[str, list[np.ndarray]],
                 view: Intrinsics | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One sample's triangles: positions (N, 4) float32 (x, y, z, 1 on the object / 0 elsewhere)
        and faces (F, 3) uint32; ``vertices`` None or empty: no object. With ``view``, background
        shapes wholly outside that camera's frustum are left out (a crop sees little of an arena)."""
        pos, flags, faces, start = [], [], [], 0
        if vertices is not None and len(vertices):
            pos.append(vertices)
            flags.append(np.ones(len(vertices), np.float32))
            faces.append(self.object_faces)
            start = len(vertices)
        for kind, mats in background.items():
            if len(mats):
                if kind not in self.background_groups:
                    raise ValueError(f"background shape {kind!r}: expected one of {', '.join(UNITS)}")
                g = self.background_groups[kind]
                mats = np.asarray(mats)
                if view is not None:
                    mats = mats[in_frustum(mats, view)]
                    if not len(mats):
                        continue
                v = g.place(mats)
                pos.append(v)
                flags.append(np.zeros(len(v), np.float32))
                faces.append(g.faces_for(len(mats), start))
                start += len(v)
        out = np.empty((start, 4), np.float32)
        if start:
            out[:, :3] = np.concatenate(pos)
            out[:, 3] = np.concatenate(flags)
        return out, (np.concatenate(faces).astype(np.uint32, copy=False) if faces else np.zeros((0, 3), np.uint32))

    def render_many(self, geometries: list[tuple[np.ndarray, np.ndarray]],
                    views: list[tuple[int, Intrinsics, float, float]]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Depth (H, W) float32 metres (0: nothing) and object mask (H, W) bool of each view
        ``(geometry index, intrinsics, near, far)``, in one batch."""
        return self.raster.render(geometries, [(g, projection(k, n, f), k.width, k.height) for g, k, n, f in views], self.cull)

    def render(self, k: Intrinsics, vertices: np.ndarray, background: dict[str, list[np.ndarray]],
               near: float, far: float) -> np.ndarray:
        """Depth (H, W) float32 metres (0: nothing) of the object vertices and background shapes."""
        return self.render_many([self.geometry(vertices, background)], [(0, k, near, far)])[0][0]
