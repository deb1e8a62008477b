"""Visual geometry of a skeleton and its background, posed per sample and rendered by pyrender.

Visual matrices may carry scale (a unit sphere becomes an ellipsoid): only depth is rendered,
so normals never matter.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from skeletons import Skeleton, URDFError
from synth.camera import Intrinsics
from synth.gl import pixel_offset, pyrender, renderer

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
    """Unit primitives: box of side 1, cylinder of radius 1 and height 1 along z, sphere of radius 1."""
    if kind == "box":
        return trimesh.creation.box((1.0, 1.0, 1.0))
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=1.0, height=1.0, sections=20)
    return trimesh.creation.icosphere(subdivisions=2, radius=1.0)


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


class _Group:
    """Visuals sharing one mesh, transformed together: vertices (V, 3), faces (F, 3)."""

    def __init__(self, mesh: trimesh.Trimesh, members: list[int]):
        self.vertices = np.asarray(mesh.vertices, np.float64)
        self.faces = np.asarray(mesh.faces, np.uint32)
        self.members = members

    def place(self, matrices: np.ndarray) -> np.ndarray:
        """(N, 4, 4) -> (N * V, 3) vertices."""
        return (np.einsum("nij,vj->nvi", matrices[:, :3, :3], self.vertices) + matrices[:, None, :3, 3]).reshape(-1, 3)

    def faces_for(self, n: int, start: int) -> np.ndarray:
        return (self.faces[None] + (start + len(self.vertices) * np.arange(n, dtype=np.uint32))[:, None, None]).reshape(-1, 3)


class DepthScene:
    """The object's visuals and background shapes, merged into one mesh per sample.

    pyrender spends most of a small frame on per-draw overhead, so a sample is one vertex
    upload and one draw call; the renderer frees the previous sample's buffers.
    """

    def __init__(self, skel: Skeleton):
        self.visuals = visuals(skel)
        groups: dict[int, tuple[trimesh.Trimesh, list[int]]] = {}
        for i, v in enumerate(self.visuals):
            groups.setdefault(id(v.mesh), (v.mesh, []))[1].append(i)
        self.groups = [_Group(m, idx) for m, idx in groups.values()]
        starts = np.cumsum([0] + [len(g.vertices) * len(g.members) for g in self.groups])
        self.object_faces = np.concatenate(
            [g.faces_for(len(g.members), int(s0)) for g, s0 in zip(self.groups, starts[:-1], strict=True)])
        self.background_groups = {k: _Group(unit(k), []) for k in ("box", "cylinder", "sphere")}
        self.scene = pyrender.Scene()
        self.camera = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0, znear=0.05, zfar=10.0)
        self.scene.add(self.camera, pose=GL_FROM_CV)
        self.node = None

    def object_matrices(self, links: np.ndarray, scale: float) -> np.ndarray:
        """Camera-frame matrices (V, 4, 4) of the visuals from link poses (L, 4, 4) and global scale."""
        size = np.diag([scale, scale, scale, 1.0])
        return np.stack([links[v.link] @ size @ v.local for v in self.visuals])

    def object_vertices(self, objects: np.ndarray) -> np.ndarray:
        """All object vertices (N, 3) for visual matrices (V, 4, 4)."""
        return np.concatenate([g.place(objects[g.members]) for g in self.groups])

    def render(self, k: Intrinsics, vertices: np.ndarray, background: dict[str, list[np.ndarray]],
               near: float, far: float) -> np.ndarray:
        """Depth (H, W) float32 metres (0: nothing) of the object vertices and background shapes."""
        pos, faces, start = [vertices], [self.object_faces], len(vertices)
        for kind, mats in background.items():
            if mats:
                g = self.background_groups[kind]
                pos.append(g.place(np.asarray(mats)))
                faces.append(g.faces_for(len(mats), start))
                start += len(mats) * len(g.vertices)
        prim = pyrender.Primitive(positions=np.concatenate(pos).astype(np.float32), indices=np.concatenate(faces),
                                  mode=pyrender.GLTF.TRIANGLES)
        if self.node is not None:
            self.scene.remove_node(self.node)
        self.node = self.scene.add(pyrender.Mesh([prim]))
        cam = self.camera
        dx, dy = pixel_offset()  # pyrender puts pixel edges at integers; the rasteriser adds its own offset
        cam.fx, cam.fy, cam.cx, cam.cy = k.fx, k.fy, k.cx + 0.5 + dx, k.cy + 0.5 + dy
        cam.znear, cam.zfar = near, far
        return renderer(k.width, k.height).render(self.scene, flags=pyrender.RenderFlags.DEPTH_ONLY)
