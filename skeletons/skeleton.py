"""The Skeleton: a URDF compiled once into keypoints, home pose and joint screws, with FK."""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import torch

from skeletons.kinematics import JointModel, LinkModel, Tree, fk_joints, fk_links, fk_links_scaled, fk_twists
from skeletons.model import default_keypoint_links, joint_model, link_model, link_tree
from skeletons.sidecar import Sidecar, load_sidecar
from skeletons.urdf import MeshPolicy, ParsedURDF, URDFError, parse

BUILTIN_DIR = Path(__file__).resolve().parent
BUILTINS = ("mouse", "fish", "hand")


@dataclass(frozen=True)
class Skeleton:
    """An articulated object: T keypoints in kinematic order (parents first) and D joints.

    home: (T, 3) float64 keypoint positions at the zero configuration, metres, root frame.
    limits: (D, 2) float64 joint limits (lower, upper).
    """

    name: str
    urdf_path: Path
    keypoints: tuple[str, ...]
    keypoint_links: tuple[str, ...]
    parents: tuple[int, ...]
    home: torch.Tensor
    subsets: dict[str, tuple[int, ...]]
    dof_names: tuple[str, ...]
    limits: torch.Tensor
    sidecar: Sidecar
    urdf: ParsedURDF
    joints: JointModel
    link_names: tuple[str, ...]
    links: LinkModel

    @property
    def tree(self) -> Tree:
        return Tree.from_parents(self.parents)

    @property
    def num_keypoints(self) -> int:
        return len(self.keypoints)

    def fk(self, xi: torch.Tensor) -> torch.Tensor:
        """Free twists (..., T, 6) -> keypoints (..., T, 3) in metres (paper Eq. 4 on the tree)."""
        return fk_twists(xi, self.home, self.tree)

    def fk_dof(self, q: torch.Tensor, root: torch.Tensor | None = None) -> torch.Tensor:
        """Joint values (..., D) and optional root pose (..., 4, 4) -> keypoints (..., T, 3), metres."""
        if q.shape[-1:] != (len(self.dof_names),):
            raise ValueError(f"fk_dof: expected joint values of shape (..., {len(self.dof_names)}), got {tuple(q.shape)}")
        return fk_joints(q, self.joints, root)

    def fk_links(self, q: torch.Tensor, root: torch.Tensor | None = None) -> torch.Tensor:
        """Joint values (..., D) -> poses (..., L, 4, 4) of every link in ``link_names``."""
        if q.shape[-1:] != (len(self.dof_names),):
            raise ValueError(f"fk_links: expected joint values of shape (..., {len(self.dof_names)}), got {tuple(q.shape)}")
        return fk_links(q, self.joints, root)

    def fk_links_scaled(self, q: torch.Tensor, offset_scale: torch.Tensor, root: torch.Tensor | None = None) -> torch.Tensor:
        """Like :meth:`fk_links` with every joint origin's translation scaled per link,
        offset_scale (..., L): shape variation (global size, bone lengths) for data synthesis."""
        return fk_links_scaled(q, self.joints, self.links, offset_scale, root)

    def keypoint_link_index(self) -> list[int]:
        """Index in ``link_names`` of each keypoint's link."""
        return [self.link_names.index(n) for n in self.keypoint_links]

    def sha256(self) -> str:
        """Digest of the URDF file (and sidecar), to tie data sets to the skeleton that made them."""
        h = hashlib.sha256(self.urdf_path.read_bytes())
        if self.sidecar.path is not None:
            h.update(self.sidecar.path.read_bytes())
        return h.hexdigest()


def resolve_path(name_or_path: str | os.PathLike) -> Path:
    """A built-in name (mouse, fish, hand) or a path to a URDF file."""
    if str(name_or_path) in BUILTINS:
        return BUILTIN_DIR / f"{name_or_path}.urdf"
    return Path(name_or_path)


def skeleton_name(path: Path, robot_name: str) -> str:
    """The name of a skeleton in data/, runs/ and reports/: a built-in's own, else the URDF's robot name
    made safe for a folder, namespaced as ``urdf-<name>`` when it would clash with a built-in."""
    if path.resolve() in {resolve_path(b).resolve() for b in BUILTINS}:
        return path.stem
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", robot_name or path.stem).strip("._") or path.stem
    return f"urdf-{safe}" if safe in BUILTINS else safe


def is_urdf_path(name_or_path: str | os.PathLike) -> bool:
    """True for a path to a URDF file (as opposed to a built-in skeleton's name)."""
    return str(name_or_path) not in BUILTINS


def load(name_or_path: str | os.PathLike, package_dirs: tuple[str | os.PathLike, ...] = (),
         allow_outside: bool = False) -> Skeleton:
    """Load and check a skeleton; raises :class:`URDFError` with one line naming the file."""
    path = resolve_path(name_or_path)
    parsed = parse(path, MeshPolicy(tuple(Path(p) for p in package_dirs), allow_outside))
    sidecar = load_sidecar(path)
    tree = link_tree(parsed.robot)
    kp = sidecar.keypoints or {n: n for n in default_keypoint_links(tree)}
    joints, dof_names, limits, parents = joint_model(tree, list(kp.values()), str(path))
    names = list(kp)
    subsets = {"all": tuple(range(len(names)))}
    for sub, members in sidecar.subsets.items():
        missing = [m for m in members if m not in kp]
        if missing:
            raise URDFError(f"{sidecar.path}: subset {sub!r} names unknown keypoints {missing}")
        subsets[sub] = tuple(names.index(m) for m in members)
    return Skeleton(
        name=skeleton_name(path, parsed.robot.name), urdf_path=path, keypoints=tuple(names), keypoint_links=tuple(kp.values()),
        parents=tuple(parents), home=joints.home, subsets=subsets, dof_names=tuple(dof_names),
        limits=torch.tensor(limits, dtype=torch.float64).reshape(-1, 2), sidecar=sidecar,
        urdf=parsed, joints=joints, link_names=tree.names, links=link_model(tree),
    )
