"""Batched forward kinematics on kinematic trees as products of exponentials (paper Eqs. 4, 7).

Pure tensor functions over index structures compiled once (see :mod:`skeletons.model`):
nothing here knows about URDF files or names.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from skeletons.lie import exp, transform_points


@dataclass(frozen=True)
class Tree:
    """Parent structure of N nodes, parents before children: parents[n] is n's parent (-1: a root)."""

    parents: tuple[int, ...]

    @staticmethod
    def from_parents(parents: Sequence[int]) -> Tree:
        for n, p in enumerate(parents):
            if p >= n:
                raise ValueError(f"parents must precede children: node {n} has parent {p}")
        return Tree(tuple(int(p) for p in parents))

    def subtree(self, node: int) -> list[int]:
        """The node and all its descendants, in order."""
        inside = {node}
        for n, p in enumerate(self.parents):
            if p in inside:
                inside.add(n)
        return sorted(inside)

    def neighbours(self) -> list[list[int]]:
        """Each node's parent and children, as an undirected graph."""
        out: list[list[int]] = [[] for _ in self.parents]
        for n, p in enumerate(self.parents):
            if p >= 0:
                out[n].append(p)
                out[p].append(n)
        return [sorted(a) for a in out]

    def _breadth_first(self, root: int) -> tuple[list[int], dict[int, int], dict[int, int]]:
        """From ``root`` over the undirected tree: nodes in visiting order, each one's parent (root: -1)
        and its hops from the root."""
        nbrs, order, parent, depth = self.neighbours(), [root], {root: -1}, {root: 0}
        for n in order:
            for m in nbrs[n]:
                if m not in parent:
                    parent[m], depth[m] = n, depth[n] + 1
                    order.append(m)
        return order, parent, depth

    def centre(self) -> int:
        """The node whose farthest node is fewest hops away (the first such): a chain's middle."""
        return min(range(len(self.parents)), key=lambda n: max(self._breadth_first(n)[2].values()))

    def rerooted(self, root: int) -> tuple[Tree, tuple[int, ...]]:
        """The same undirected tree hung from ``root``: (the tree over the new order, order), where
        new node i is old node ``order[i]``, breadth first from the root (parents before children)."""
        order, parent, _ = self._breadth_first(root)
        if len(order) != len(self.parents):
            raise ValueError(f"rerooted: node {root} reaches {len(order)} of {len(self.parents)} nodes (a forest)")
        index = {n: i for i, n in enumerate(order)}
        return Tree(tuple(-1 if parent[n] < 0 else index[parent[n]] for n in order)), tuple(order)


def compose(local: torch.Tensor, tree: Tree) -> torch.Tensor:
    """Accumulate transforms down a tree: ``G_n = G_parent(n) @ local_n``.

    local: (..., N, 4, 4) -> (..., N, 4, 4). One matmul per node, in order: measured faster than
    batching by tree level (which must gather and concatenate per level) at batch 1 to 4096.
    """
    n = local.shape[-3]
    if n != len(tree.parents):
        raise ValueError(f"compose: {n} transforms for a tree of {len(tree.parents)} nodes")
    g: list[torch.Tensor] = []
    for t, p in enumerate(tree.parents):
        g.append(local[..., t, :, :] if p < 0 else g[p] @ local[..., t, :, :])
    return torch.stack(g, -3)


def fk_twists(xi: torch.Tensor, home: torch.Tensor, tree: Tree) -> torch.Tensor:
    """Free parameterisation (paper Eq. 4 on a tree): ``x'_t = (prod_{k in root..t} e^xi_k) x_t``.

    xi: (..., T, 6) twists in the home (camera/world) frame; home: (T, 3) -> (..., T, 3).
    """
    if xi.shape[-2:] != (home.shape[0], 6):
        raise ValueError(f"fk: expected twists of shape (..., {home.shape[0]}, 6), got {tuple(xi.shape)}")
    g = compose(exp(xi), tree)
    return transform_points(g, home.to(xi))


@dataclass(frozen=True)
class JointModel:
    """URDF joints as spatial screw axes at home, compiled for :func:`fk_joints`.

    screws: (A, 6) unit screws of the actuated joints (revolute, continuous, prismatic, mimic
    included) in the root frame at the zero configuration; source[a], scale[a], offset[a]: the
    joint value is ``scale * q[source] + offset`` (a mimic follows its master). tree: actuated
    joints' nearest actuated ancestors. frames[t]: the last actuated joint on keypoint t's path
    (-1: rigid with the root); home: (T, 3) keypoint positions at zero. link_frames and
    link_home (L, 4, 4): the same for every link's full pose.
    """

    screws: torch.Tensor
    source: torch.Tensor
    scale: torch.Tensor
    offset: torch.Tensor
    tree: Tree
    frames: tuple[int, ...]
    home: torch.Tensor
    link_frames: tuple[int, ...]
    link_home: torch.Tensor


def _joint_transforms(q: torch.Tensor, model: JointModel) -> torch.Tensor:
    """(..., D) -> (..., 1 + A, 4, 4): identity, then ``prod_{a' in root..a} e^(S_a' q_a')``."""
    dt, dev = q.dtype, q.device
    vals = q.index_select(-1, model.source.to(dev)) * model.scale.to(dev, dt) + model.offset.to(dev, dt)
    g = compose(exp(vals[..., None] * model.screws.to(dev, dt)), model.tree)  # (..., A, 4, 4)
    eye = torch.eye(4, dtype=dt, device=dev).expand(*g.shape[:-3], 1, 4, 4)
    return torch.cat([eye, g], -3)


def fk_joints(q: torch.Tensor, model: JointModel, root: torch.Tensor | None = None) -> torch.Tensor:
    """URDF forward kinematics as a product of exponentials: ``x_t = root prod_a e^(S_a q_a) x_t0``.

    q: (..., D) joint values; root: optional (..., 4, 4) pose of the root link -> (..., T, 3).
    """
    g = _joint_transforms(q, model)
    frames = torch.tensor([f + 1 for f in model.frames], device=q.device)
    x = transform_points(g.index_select(-3, frames), model.home.to(q))
    if root is not None:
        x = transform_points(root.to(q)[..., None, :, :], x)
    return x


def fk_links(q: torch.Tensor, model: JointModel, root: torch.Tensor | None = None) -> torch.Tensor:
    """Full poses of every link: (..., D) -> (..., L, 4, 4), ``root prod_a e^(S_a q_a) M_link``."""
    g = _joint_transforms(q, model)
    frames = torch.tensor([f + 1 for f in model.link_frames], device=q.device)
    poses = g.index_select(-3, frames) @ model.link_home.to(q)
    if root is not None:
        poses = root.to(q)[..., None, :, :] @ poses
    return poses


@dataclass(frozen=True)
class LinkModel:
    """URDF joints in their own frames, for kinematics with per-sample bone lengths.

    origins: (L, 4, 4) joint origin of each link's parent joint (identity for the root);
    axes: (L, 6) local unit screw (zero for fixed joints and the root); joint[l]: index of the
    link's joint value in the JointModel's actuated order (-1: none); tree: the link tree.
    """

    origins: torch.Tensor
    axes: torch.Tensor
    joint: tuple[int, ...]
    tree: Tree


def fk_links_scaled(q: torch.Tensor, joints: JointModel, links: LinkModel, offset_scale: torch.Tensor,
                    root: torch.Tensor | None = None) -> torch.Tensor:
    """Link poses (..., L, 4, 4) with each joint origin's translation scaled by
    ``offset_scale`` (..., L): ``G_l = G_parent(l) O_l(scaled) e^(axis_l q_l)``."""
    dt, dev = q.dtype, q.device
    vals = q.index_select(-1, joints.source.to(dev)) * joints.scale.to(dev, dt) + joints.offset.to(dev, dt)
    vals = torch.cat([torch.zeros_like(vals[..., :1]), vals], -1)  # position 0: no joint
    per_link = vals.index_select(-1, torch.tensor([j + 1 for j in links.joint], device=dev))
    motion = exp(per_link[..., None] * links.axes.to(dev, dt))
    origins = links.origins.to(dev, dt).expand(*offset_scale.shape, 4, 4).clone()
    origins[..., :3, 3] = origins[..., :3, 3] * offset_scale[..., None].to(dt)
    poses = compose(origins @ motion, links.tree)
    if root is not None:
        poses = root.to(dt)[..., None, :, :] @ poses
    return poses
