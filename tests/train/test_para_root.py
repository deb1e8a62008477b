"""para hung from its skeleton's centre (``para_root=centre``): the tree it composes on, and that seq,
the tracker's twists and the keypoints all see the same pose as on the skeleton's own tree."""

from __future__ import annotations

import networkx as nx
import pytest
import torch
from scipy.spatial.transform import Rotation

import skeletons
from skeletons.kinematics import Tree, compose
from skeletons.lie import exp, inverse, transform_points
from train.config import resolve
from train.models import Para, Seq


def _graph(tree: Tree, order: tuple[int, ...] | None = None) -> nx.Graph:
    label = (lambda n: n) if order is None else (lambda n: order[n])
    return nx.Graph([(label(n), label(p)) for n, p in enumerate(tree.parents) if p >= 0])


@pytest.mark.parametrize("name", ["mouse", "fish", "hand"])
def test_the_centre_and_the_rerooted_tree_agree_with_networkx(name: str) -> None:
    tree = skeletons.load(name).tree
    centre = tree.centre()
    assert centre == min(nx.center(_graph(tree)))
    new, order = tree.rerooted(centre)
    assert order[0] == centre and sorted(order) == list(range(len(order)))
    assert Tree.from_parents(new.parents) == new  # parents before children
    assert nx.utils.graphs_equal(_graph(new, order), _graph(tree))  # the same bones
    depth = nx.single_source_shortest_path_length(_graph(tree), centre)
    assert max(len(nx.shortest_path(_graph(new), 0, n)) - 1 for n in range(len(order))) == max(depth.values())


def test_a_rigid_inverse_matches_torch() -> None:
    xi = torch.randn(20, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 2
    g = exp(xi)
    assert torch.allclose(inverse(g), torch.linalg.inv(g), atol=1e-12)


def _para(obj: str, *extra: str) -> Para:
    return Para(resolve(obj, "para", "tiny", ["para_root=centre", *extra]), skeletons.load(obj), 300.0)


def test_the_fish_is_hung_from_its_middle_and_a_head_twist_moves_the_head_alone() -> None:
    para = _para("fish")
    assert para.twist_tree.parents[:3] == (-1, 0, 0) and int(para.unorder[10]) == 0
    image = torch.rand(1, 1, 32, 32)
    home = para.home.double()
    node = int(para.unorder[0])  # the head's node, a leaf of the twist tree turning about keypoint 1
    rot = Rotation.from_rotvec([0.2, -0.4, 0.3])
    with torch.no_grad():
        bias = torch.zeros(21, 6)
        bias[node, :3] = torch.tensor(rot.as_rotvec(), dtype=torch.float32)
        para.head.bias.copy_(bias.flatten())
        out = para(image)[0].double()
    expected = home.clone()
    expected[0] = torch.from_numpy(rot.apply((home[0] - home[1]).numpy())) + home[1]
    assert torch.allclose(out, expected, atol=1e-5)


@pytest.mark.parametrize("root", ["twist", "6d"])
def test_a_centre_rooted_paras_local_transforms_make_its_pose_on_the_skeletons_tree(root: str) -> None:
    para = _para("fish", f"root_rotation={root}")
    torch.nn.init.normal_(para.head.weight, std=0.05)
    torch.nn.init.normal_(para.head.bias, std=0.3)
    image = torch.rand(3, 1, 32, 32)
    cfg = resolve("fish", "seq", "tiny", ["para_root=centre", f"root_rotation={root}"])
    seq = Seq(cfg, skeletons.load("fish"), 300.0, para)
    fine = torch.nn.functional.interpolate(image, scale_factor=cfg.seq.upsample)
    with torch.no_grad():
        local, pose = para.local(image), para(image)
        assert torch.allclose(transform_points(compose(local, skeletons.load("fish").tree), para.home), pose, atol=1e-5)
        assert torch.allclose(exp(para.twists(image)), local, atol=1e-5)
        assert torch.allclose(seq(fine, torch.tensor([[0.0, 0.0, 800.0]] * 3), upto=0), pose, atol=1e-5)
