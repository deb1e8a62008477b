"""Compile a checked URDF into kinematic index structures: link homes, screw axes, keypoints."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import yourdfpy

from skeletons.kinematics import JointModel, LinkModel, Tree
from skeletons.urdf import MOVABLE, URDFError


@dataclass(frozen=True)
class LinkTree:
    """Links in topological order with their parent joint and zero-configuration pose."""

    names: tuple[str, ...]
    parent_joint: tuple[yourdfpy.Joint | None, ...]
    parent_link: tuple[int, ...]
    home: np.ndarray  # (L, 4, 4) link frames at q = 0 in the root frame


def _origin(j: yourdfpy.Joint) -> np.ndarray:
    return np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)


def link_tree(robot: yourdfpy.Robot) -> LinkTree:
    """Order links root-first, depth-first, children in the file's joint order."""
    children: dict[str, list[yourdfpy.Joint]] = {}
    has_parent = set()
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
        has_parent.add(j.child)
    root = next(link.name for link in robot.links if link.name not in has_parent)
    names, pj, pl, homes = [], [], [], []
    stack: list[tuple[str, yourdfpy.Joint | None, int]] = [(root, None, -1)]
    while stack:  # depth-first, so each branch's joints are contiguous
        name, joint, parent = stack.pop()
        names.append(name)
        pj.append(joint)
        pl.append(parent)
        homes.append(np.eye(4) if joint is None else homes[parent] @ _origin(joint))
        me = len(names) - 1
        stack += [(j.child, j, me) for j in reversed(children.get(name, []))]
    return LinkTree(tuple(names), tuple(pj), tuple(pl), np.stack(homes))


def screw(j: yourdfpy.Joint, frame: np.ndarray) -> np.ndarray:
    """Spatial screw (omega, v) of joint j whose frame at home is ``frame`` (4x4)."""
    axis = np.array([1.0, 0, 0]) if j.axis is None else np.asarray(j.axis, dtype=np.float64)
    axis = frame[:3, :3] @ (axis / np.linalg.norm(axis))
    if j.type == "prismatic":
        return np.concatenate([np.zeros(3), axis])
    return np.concatenate([axis, -np.cross(axis, frame[:3, 3])])


def joint_limits(j: yourdfpy.Joint) -> tuple[float, float]:
    """(lower, upper); continuous joints and missing limits span one turn."""
    if j.type == "continuous" or j.limit is None or j.limit.lower is None or j.limit.upper is None:
        return (-math.pi, math.pi)
    return (float(j.limit.lower), float(j.limit.upper))


def default_keypoint_links(tree: LinkTree) -> list[str]:
    """Without a sidecar: the root plus every link that starts a new bone (a joint with a
    non-zero offset), taking the deepest link of any zero-offset chain below it."""
    kids: dict[int, list[int]] = {}
    for i, p in enumerate(tree.parent_link):
        kids.setdefault(p, []).append(i)
    out = []
    for i, j in enumerate(tree.parent_joint):
        if j is not None and np.linalg.norm(_origin(j)[:3, 3]) < 1e-9:
            continue
        node = i
        while len(kids.get(node, [])) == 1:
            nxt = kids[node][0]
            if np.linalg.norm(_origin(tree.parent_joint[nxt])[:3, 3]) >= 1e-9:
                break
            node = nxt
        out.append(tree.names[node])
    return out


def joint_model(
    tree: LinkTree, keypoint_links: Sequence[str], path: str
) -> tuple[JointModel, list[str], list[tuple[float, float]], list[int]]:
    """Screw-axis model of the URDF's joints plus the keypoint tree.

    Returns (model, dof names, dof limits, keypoint parents).
    """
    index = {n: i for i, n in enumerate(tree.names)}
    for name in keypoint_links:
        if name not in index:
            raise URDFError(f"{path}: keypoint link {name!r} is not a link of the URDF")
    actuated = [i for i, j in enumerate(tree.parent_joint) if j is not None and j.type in MOVABLE]
    masters = [i for i in actuated if tree.parent_joint[i].mimic is None]
    dof_index = {tree.parent_joint[i].name: d for d, i in enumerate(masters)}
    act_pos = {link: a for a, link in enumerate(actuated)}

    def nearest_actuated(link: int) -> int:  # position in `actuated`, -1 for none
        while link >= 0 and link not in act_pos:
            link = tree.parent_link[link]
        return act_pos.get(link, -1)

    source, scale, offset = [], [], []
    for i in actuated:
        j = tree.parent_joint[i]
        if j.mimic is None:
            source.append(dof_index[j.name]), scale.append(1.0), offset.append(0.0)
        else:
            if j.mimic.joint not in dof_index:
                raise URDFError(f"{path}: joint {j.name!r} mimics {j.mimic.joint!r}, which is not an independent movable joint")
            source.append(dof_index[j.mimic.joint])
            scale.append(float(j.mimic.multiplier if j.mimic.multiplier is not None else 1.0))
            offset.append(float(j.mimic.offset if j.mimic.offset is not None else 0.0))
    screws = np.stack([screw(tree.parent_joint[i], tree.home[i]) for i in actuated])
    act_parents = [nearest_actuated(tree.parent_link[i]) for i in actuated]
    kp_idx = [index[n] for n in keypoint_links]
    model = JointModel(
        screws=torch.tensor(screws),
        source=torch.tensor(source),
        scale=torch.tensor(scale, dtype=torch.float64),
        offset=torch.tensor(offset, dtype=torch.float64),
        tree=Tree.from_parents(act_parents),
        frames=tuple(nearest_actuated(i) for i in kp_idx),
        home=torch.tensor(tree.home[kp_idx, :3, 3]),
        link_frames=tuple(nearest_actuated(i) for i in range(len(tree.names))),
        link_home=torch.tensor(tree.home),
    )
    return model, list(dof_index), [joint_limits(tree.parent_joint[i]) for i in masters], _keypoint_parents(tree, kp_idx, path)


def _keypoint_parents(tree: LinkTree, kp_idx: Sequence[int], path: str) -> list[int]:
    pos = {link: t for t, link in enumerate(kp_idx)}
    parents = []
    for t, link in enumerate(kp_idx):
        p = tree.parent_link[link]
        while p >= 0 and p not in pos:
            p = tree.parent_link[p]
        if p >= 0 and pos[p] > t:
            raise URDFError(f"{path}: keypoint {tree.names[link]!r} is listed before its parent keypoint {tree.names[p]!r}")
        if p < 0 and t > 0:
            raise URDFError(f"{path}: keypoint {tree.names[link]!r} has no keypoint ancestor; "
                            "the first keypoint must be the root of the others")
        parents.append(pos[p] if p >= 0 else -1)
    return parents


def link_model(tree: LinkTree) -> LinkModel:
    """Local-frame joint model of every link (see :class:`LinkModel`)."""
    actuated = [i for i, j in enumerate(tree.parent_joint) if j is not None and j.type in MOVABLE]
    pos = {link: a for a, link in enumerate(actuated)}
    axes = np.zeros((len(tree.names), 6))
    for i in actuated:
        j = tree.parent_joint[i]
        axis = np.array([1.0, 0, 0]) if j.axis is None else np.asarray(j.axis, dtype=np.float64)
        axis = axis / np.linalg.norm(axis)
        axes[i] = np.concatenate([np.zeros(3), axis]) if j.type == "prismatic" else np.concatenate([axis, np.zeros(3)])
    origins = np.stack([np.eye(4) if j is None else _origin(j) for j in tree.parent_joint])
    return LinkModel(origins=torch.tensor(origins), axes=torch.tensor(axes),
                     joint=tuple(pos.get(i, -1) for i in range(len(tree.names))),
                     tree=Tree.from_parents(tree.parent_link))
