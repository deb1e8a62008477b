"""Writes the built-in URDFs (mouse, fish, hand) and their shared ellipsoid mesh.

The committed ``skeletons/*.urdf`` files are this module's output (``python -m skeletons
author``); a test regenerates them and compares, so edit the specs here, not the XML.
Bodies are overlapping ellipsoids: one unit-sphere mesh, scaled per visual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

MESH = "meshes/ellipsoid.obj"
Vec = tuple[float, float, float]


@dataclass
class Ellipsoid:
    center: Vec
    radii: Vec
    rpy: Vec = (0.0, 0.0, 0.0)


@dataclass
class DofSpec:
    name: str
    axis: Vec
    lower: float
    upper: float
    mimic: tuple[str, float, float] | None = None  # (master joint, multiplier, offset)


@dataclass
class Bone:
    """A keypoint link reached from ``parent`` by ``xyz``/``rpy`` then ``dofs`` (in order).

    No dofs means a fixed joint. Intermediate dummy links carry the multi-DoF chain.
    """

    name: str
    parent: str
    xyz: Vec
    dofs: list[DofSpec]
    visuals: list[Ellipsoid] = field(default_factory=list)
    rpy: Vec = (0.0, 0.0, 0.0)


def _f(v: tuple[float, ...]) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _link(name: str, visuals: list[Ellipsoid]) -> str:
    parts = [f'  <link name="{name}">']
    for e in visuals:
        parts += [
            "    <visual>",
            f'      <origin xyz="{_f(e.center)}" rpy="{_f(e.rpy)}"/>',
            f'      <geometry><mesh filename="{MESH}" scale="{_f(e.radii)}"/></geometry>',
            "    </visual>",
        ]
    parts.append("  </link>")
    return "\n".join(parts)


def _joint(name: str, kind: str, parent: str, child: str, xyz: Vec, rpy: Vec, dof: DofSpec | None) -> str:
    parts = [f'  <joint name="{name}" type="{kind}">', f'    <parent link="{parent}"/>',
             f'    <child link="{child}"/>', f'    <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>']
    if dof is not None:
        parts.append(f'    <axis xyz="{_f(dof.axis)}"/>')
        parts.append(f'    <limit lower="{dof.lower:.6g}" upper="{dof.upper:.6g}" effort="1" velocity="1"/>')
        if dof.mimic is not None:
            m, mult, off = dof.mimic
            parts.append(f'    <mimic joint="{m}" multiplier="{mult:.6g}" offset="{off:.6g}"/>')
    parts.append("  </joint>")
    return "\n".join(parts)


def urdf_text(robot: str, root: str, root_visuals: list[Ellipsoid], bones: list[Bone]) -> str:
    """URDF XML for a root link and bones; each bone's DoFs become a chain of joints."""
    out = ['<?xml version="1.0"?>', f'<robot name="{robot}">', _link(root, root_visuals)]
    zero = (0.0, 0.0, 0.0)
    for b in bones:
        if not b.dofs:
            out += [_link(b.name, b.visuals), _joint(f"{b.name}_fixed", "fixed", b.parent, b.name, b.xyz, b.rpy, None)]
            continue
        parent = b.parent
        for i, dof in enumerate(b.dofs):
            last = i == len(b.dofs) - 1
            child = b.name if last else f"{b.name}_{dof.name}_link"
            out.append(_link(child, b.visuals if last else []))
            xyz, rpy = (b.xyz, b.rpy) if i == 0 else (zero, zero)
            out.append(_joint(f"{b.name}_{dof.name}", "revolute", parent, child, xyz, rpy, dof))
            parent = child
    out.append("</robot>")
    return "\n".join(out) + "\n"


def mouse() -> str:
    """Lab mouse, 5 spine keypoints from head to tail base, about 9 cm plus a tail."""
    spine = [("neck", 0.018), ("back", 0.028), ("hip", 0.028), ("tail_base", 0.018)]
    body = {  # visual of each keypoint link: the body segment behind it
        "neck": Ellipsoid((-0.013, 0, 0.001), (0.019, 0.0125, 0.0105)),
        "back": Ellipsoid((-0.014, 0, 0.002), (0.020, 0.0165, 0.0135)),
        "hip": Ellipsoid((-0.009, 0, 0.001), (0.017, 0.016, 0.0125)),
        "tail_base": Ellipsoid((-0.040, 0, -0.004), (0.042, 0.0025, 0.0025), (0, -0.12, 0)),
    }
    bones, parent = [], "head"
    for name, length in spine:
        dofs = [DofSpec("yaw", (0, 0, 1), -0.6, 0.6), DofSpec("pitch", (0, 1, 0), -0.35, 0.35)]
        bones.append(Bone(name, parent, (-length, 0, 0), dofs, [body[name]]))
        parent = name
    head = [Ellipsoid((0.004, 0, 0.001), (0.017, 0.0095, 0.0085)),
            Ellipsoid((-0.004, 0.006, 0.007), (0.003, 0.0035, 0.004)),  # ears
            Ellipsoid((-0.004, -0.006, 0.007), (0.003, 0.0035, 0.004))]
    return urdf_text("mouse", "head", head, bones)


FISH_LENGTH = 0.036
FISH_SEGMENTS = 20


def _fish_profile(u: float) -> tuple[float, float]:
    """Half width and half height (m) of a zebrafish body at fraction u of its length."""
    shape = math.sin(math.pi * min(1.0, (u + 0.04) ** 0.7)) ** 0.8
    return 0.0003 + 0.0022 * shape, 0.0003 + 0.0032 * shape


def fish() -> str:
    """Adult zebrafish, 21 spine keypoints from snout (root) to tail tip, 3.6 cm."""
    step = FISH_LENGTH / FISH_SEGMENTS
    names = [f"s{k:02d}" for k in range(FISH_SEGMENTS + 1)]

    def segment(k: int) -> Ellipsoid:
        w, h = _fish_profile((k + 0.5) / FISH_SEGMENTS)
        return Ellipsoid((-step / 2, 0, 0), (0.75 * step, w, h))

    bones = []
    for k in range(1, FISH_SEGMENTS + 1):
        dofs = [DofSpec("yaw", (0, 0, 1), -0.35, 0.35), DofSpec("pitch", (0, 1, 0), -0.05, 0.05)]
        vis = [segment(k)] if k < FISH_SEGMENTS else [Ellipsoid((-0.0028, 0, 0), (0.003, 0.00025, 0.0032))]
        bones.append(Bone(names[k], names[k - 1], (-step, 0, 0), dofs, vis))
    return urdf_text("fish", names[0], [segment(0)], bones)


FINGERS = {  # name: (MCP position on the palm, phalanx lengths, half thickness)
    "index": ((0.024, 0.045, 0.0), (0.040, 0.024, 0.020), 0.0090),
    "middle": ((0.004, 0.048, 0.0), (0.044, 0.028, 0.021), 0.0092),
    "ring": ((-0.015, 0.045, 0.0), (0.041, 0.027, 0.021), 0.0086),
    "pinky": ((-0.032, 0.038, 0.0), (0.032, 0.019, 0.019), 0.0078),
}


def _phalanx(length: float, radius: float) -> list[Ellipsoid]:
    """Bone along +y from the keypoint, with a knuckle sphere at the joint."""
    return [Ellipsoid((0, length / 2, 0), (radius, 0.62 * length, 0.9 * radius)),
            Ellipsoid((0, 0, 0), (radius * 1.05, radius * 1.05, radius))]


def hand() -> str:
    """Right hand, palm-centred tree: 2 wrist points, 4 fingers x 4 keypoints, thumb x 4.

    Palm frame: x radial (towards the thumb), y towards the fingers, z out of the palm.
    Flexion is positive about +x (fingers curl to +z); DIP joints mimic PIP (x 2/3).
    """
    bones = [Bone("wrist_radial", "palm", (0.022, -0.046, 0.0), []),
             Bone("wrist_ulnar", "palm", (-0.022, -0.046, 0.0), [])]
    for f, (mcp, (l1, l2, l3), r) in FINGERS.items():
        bones.append(Bone(f"{f}_mcp", "palm", mcp, [
            DofSpec("abd", (0, 0, 1), -0.35, 0.35), DofSpec("flex", (1, 0, 0), -0.35, 1.6)], _phalanx(l1, r)))
        bones.append(Bone(f"{f}_pip", f"{f}_mcp", (0, l1, 0), [DofSpec("flex", (1, 0, 0), 0.0, 1.9)], _phalanx(l2, 0.92 * r)))
        bones.append(Bone(f"{f}_dip", f"{f}_pip", (0, l2, 0), [
            DofSpec("flex", (1, 0, 0), 0.0, 1.27, mimic=(f"{f}_pip_flex", 2 / 3, 0.0))], _phalanx(l3 * 0.85, 0.85 * r)))
        bones.append(Bone(f"{f}_tip", f"{f}_dip", (0, l3, 0), []))
    t1, t2, t3 = 0.040, 0.032, 0.027
    bones += [
        Bone("thumb_cmc", "palm", (0.026, -0.026, -0.006), [
            DofSpec("abd", (0, 0, 1), -0.5, 0.5), DofSpec("flex", (1, 0, 0), -0.3, 0.9)],
            [Ellipsoid((0, t1 / 2, 0.002), (0.013, 0.6 * t1, 0.011))], rpy=(0.0, -0.5, -0.75)),
        Bone("thumb_mcp", "thumb_cmc", (0, t1, 0), [DofSpec("flex", (1, 0, 0), -0.2, 1.0)], _phalanx(t2, 0.0095)),
        Bone("thumb_ip", "thumb_mcp", (0, t2, 0), [DofSpec("flex", (1, 0, 0), -0.2, 1.4)], _phalanx(t3 * 0.85, 0.0088)),
        Bone("thumb_tip", "thumb_ip", (0, t3, 0), []),
    ]
    palm = [Ellipsoid((-0.003, 0.008, 0.0), (0.047, 0.052, 0.0145)),
            Ellipsoid((0.0, -0.040, 0.0), (0.033, 0.026, 0.0140))]
    return urdf_text("hand", "palm", palm, bones)


def write_mesh(path: Path) -> None:
    """Unit sphere (radius 1): every visual scales it into an ellipsoid."""
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in sphere.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(sphere.faces)]
    path.write_text("\n".join(lines) + "\n")


BUILDERS = {"mouse": mouse, "fish": fish, "hand": hand}


def write_all(folder: Path) -> list[Path]:
    """Write every built-in URDF and the mesh into ``folder``; returns the written paths."""
    paths = []
    for name, build in BUILDERS.items():
        p = folder / f"{name}.urdf"
        p.write_text(build())
        paths.append(p)
    write_mesh(folder / MESH)
    return paths + [folder / MESH]
