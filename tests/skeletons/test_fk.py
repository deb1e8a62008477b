"""Forward kinematics against pytorch-kinematics, yourdfpy and the paper's Eq. 9 gradient."""

from __future__ import annotations

import numpy as np
import pytest
import pytorch_kinematics as pk
import scipy.linalg
import torch
import yourdfpy

import skeletons
from skeletons import lie
from skeletons.model import link_tree
from skeletons.urdf import MOVABLE


def _random_q(skel: skeletons.Skeleton, n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    lo, hi = skel.limits[:, 0], skel.limits[:, 1]
    return lo + (hi - lo) * torch.rand(n, len(skel.dof_names), generator=g, dtype=torch.float64)


def _actuated_values(skel: skeletons.Skeleton, q: torch.Tensor) -> dict[str, torch.Tensor]:
    """Every movable joint's value, mimic joints expanded from their masters."""
    tree = link_tree(skel.urdf.robot)
    names = [j.name for j in tree.parent_joint if j is not None and j.type in MOVABLE]
    jm = skel.joints
    full = q[:, jm.source] * jm.scale + jm.offset
    return {n: full[:, i] for i, n in enumerate(names)}


def _pk_keypoints(skel: skeletons.Skeleton, q: torch.Tensor) -> torch.Tensor:
    chain = pk.build_chain_from_urdf(skel.urdf_path.read_bytes()).to(dtype=torch.float64)
    vals = _actuated_values(skel, q)  # pytorch-kinematics treats mimic joints as independent
    th = torch.stack([vals[n] for n in chain.get_joint_parameter_names()], 1)
    frames = chain.forward_kinematics(th)
    return torch.stack([frames[link].get_matrix()[:, :3, 3] for link in skel.keypoint_links], 1)


@pytest.mark.parametrize("name", skeletons.BUILTINS)
def test_fk_dof_matches_pytorch_kinematics(name: str) -> None:
    skel = skeletons.load(name)
    q = _random_q(skel, 1000)
    assert (skel.fk_dof(q) - _pk_keypoints(skel, q)).abs().max().item() < 1e-6


def test_fk_dof_matches_pytorch_kinematics_third_party(third_party) -> None:
    skel = skeletons.load(third_party)
    assert "extend" in skel.dof_names and "grip_mirror" not in skel.dof_names
    q = _random_q(skel, 1000)
    assert (skel.fk_dof(q) - _pk_keypoints(skel, q)).abs().max().item() < 1e-6


@pytest.mark.parametrize("which", ["hand", "third_party"])
def test_fk_dof_matches_yourdfpy_with_mimic_joints(which: str, third_party) -> None:
    skel = skeletons.load("hand" if which == "hand" else third_party)
    assert any(j.mimic is not None for j in skel.urdf.robot.joints)
    ref = yourdfpy.URDF(robot=skel.urdf.robot, build_scene_graph=True, load_meshes=False)
    assert list(ref.actuated_joint_names) == list(skel.dof_names)
    q = _random_q(skel, 40, seed=2)
    ours = skel.fk_dof(q)
    root = skel.link_names[0]
    for b in range(q.shape[0]):
        ref.update_cfg(q[b].numpy())
        pts = np.stack([ref.get_transform(frame_to=link, frame_from=root)[:3, 3] for link in skel.keypoint_links])
        assert np.abs(ours[b].numpy() - pts).max() < 1e-9


def test_fk_dof_root_pose_and_links() -> None:
    skel = skeletons.load("hand")
    q = _random_q(skel, 8, seed=4)
    root = lie.exp(torch.randn(8, 6, dtype=torch.float64))
    moved = skel.fk_dof(q, root)
    expect = lie.transform_points(root[:, None], skel.fk_dof(q))
    assert (moved - expect).abs().max() < 1e-12
    links = skel.fk_links(q, root)
    idx = [skel.link_names.index(n) for n in skel.keypoint_links]
    assert (links[:, idx, :3, 3] - moved).abs().max() < 1e-12


@pytest.mark.parametrize("name", skeletons.BUILTINS)
def test_fk_of_zero_twists_is_home(name: str) -> None:
    skel = skeletons.load(name)
    assert torch.equal(skel.fk(torch.zeros(3, skel.num_keypoints, 6, dtype=torch.float64)),
                       skel.home.expand(3, -1, -1))
    assert torch.allclose(skel.fk_dof(torch.zeros(len(skel.dof_names), dtype=torch.float64)), skel.home)


def test_root_twist_moves_home_rigidly() -> None:
    skel = skeletons.load("hand")
    xi = torch.zeros(skel.num_keypoints, 6, dtype=torch.float64)
    xi[0] = torch.tensor([0.3, -0.5, 0.9, 0.01, 0.2, -0.1])
    g = lie.exp(xi[0])
    out = skel.fk(xi)
    assert (out - lie.transform_points(g, skel.home)).abs().max() < 1e-14
    d0, d1 = torch.cdist(skel.home, skel.home), torch.cdist(out, out)
    assert (d0 - d1).abs().max() < 1e-12


def test_twist_moves_only_its_subtree() -> None:
    skel = skeletons.load("hand")
    t = skel.keypoints.index("index_pip")
    xi = torch.zeros(skel.num_keypoints, 6, dtype=torch.float64)
    xi[t] = torch.tensor([0.4, 0.1, 0.0, 0.0, 0.01, 0.0])
    moved = (skel.fk(xi) - skel.home).norm(dim=-1) > 1e-12
    assert moved.nonzero().flatten().tolist() == skel.tree.subtree(t) == [t, t + 1, t + 2]


def _eq9_gradient(skel: skeletons.Skeleton, xi: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Paper Eq. 9 on the tree, in numpy: dL/dxi_k^(j) = sum over t below k of
    u_t . [g_{1:k-1} (d e^xi_k / d xi_k^(j)) g_{k+1:t} x_t], with the derivative of the
    exponential from scipy's Frechet derivative and u_t the unit residual of keypoint t."""
    T = skel.num_keypoints
    home = np.concatenate([skel.home.numpy(), np.ones((T, 1))], 1)
    E = [scipy.linalg.expm(lie.hat(torch.tensor(x)).numpy()) for x in xi]
    path = []
    for t in range(T):
        p, chain = t, []
        while p >= 0:
            chain.insert(0, p)
            p = skel.parents[p]
        path.append(chain)
    prod = lambda ks: np.linalg.multi_dot([np.eye(4), np.eye(4), *[E[k] for k in ks]])  # noqa: E731
    grad = np.zeros_like(xi)
    for t in range(T):
        xt = prod(path[t]) @ home[t]
        u = (xt[:3] - y[t]) / np.linalg.norm(xt[:3] - y[t])
        for i, k in enumerate(path[t]):
            before, after = prod(path[t][:i]), prod(path[t][i + 1:])
            a = lie.hat(torch.tensor(xi[k])).numpy()
            for j in range(6):
                dE = scipy.linalg.expm_frechet(a, lie.hat(torch.eye(6, dtype=torch.float64)[j]).numpy(), compute_expm=False)
                grad[k, j] += u @ (before @ dE @ after @ home[t])[:3]
    return grad


def _loss(skel, xi, y):
    return (skel.fk(xi) - y).norm(dim=-1).sum()


@pytest.mark.parametrize("name", ["mouse", "hand"])
def test_gradient_agrees_with_paper_eq9(name: str) -> None:
    skel = skeletons.load(name)
    rng = np.random.default_rng(7)
    xi = rng.normal(scale=0.2, size=(skel.num_keypoints, 6))
    y = skel.home.numpy() + rng.normal(scale=0.01, size=(skel.num_keypoints, 3))
    x = torch.tensor(xi, requires_grad=True)
    _loss(skel, x, torch.tensor(y)).backward()
    assert np.abs(x.grad.numpy() - _eq9_gradient(skel, xi, y)).max() < 1e-9


def test_gradient_at_home_is_the_papers_generator_form() -> None:
    """At xi = 0 the paper's d e^xi / d xi^(j) = (d hat(xi) / d xi^(j)) e^xi is exact."""
    skel = skeletons.load("mouse")
    y = skel.home + 0.01
    x = torch.zeros(skel.num_keypoints, 6, dtype=torch.float64, requires_grad=True)
    _loss(skel, x, y).backward()
    T = skel.num_keypoints
    ref = torch.zeros(T, 6, dtype=torch.float64)
    for t in range(T):
        u = (skel.home[t] - y[t]) / (skel.home[t] - y[t]).norm()
        for k in range(t + 1):  # a chain: every k <= t is on the path
            for j in range(6):
                gen = lie.hat(torch.eye(6, dtype=torch.float64)[j])
                ref[k, j] += u @ (gen @ torch.cat([skel.home[t], torch.ones(1, dtype=torch.float64)]))[:3]
    assert (x.grad - ref).abs().max() < 1e-12


def test_fk_gradcheck_finite_differences() -> None:
    skel = skeletons.load("mouse")
    y = skel.home + 0.005
    xi = (0.1 * torch.randn(skel.num_keypoints, 6, dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: _loss(skel, x, y), (xi,), eps=1e-6, atol=1e-6)
    q = _random_q(skel, 2).requires_grad_(True)
    assert torch.autograd.gradcheck(skel.fk_dof, (q,), eps=1e-6, atol=1e-6)


def test_fk_float32() -> None:
    skel = skeletons.load("fish")
    q = _random_q(skel, 64, seed=9)
    assert (skel.fk_dof(q.float()).double() - skel.fk_dof(q)).abs().max() < 1e-6
    assert skel.fk_dof(q.float()).dtype == torch.float32


def test_fk_rejects_wrong_shapes() -> None:
    skel = skeletons.load("mouse")
    with pytest.raises(ValueError, match=r"\(\.\.\., 5, 6\)"):
        skel.fk(torch.zeros(4, 6))
    with pytest.raises(ValueError, match=r"\(\.\.\., 8\)"):
        skel.fk_dof(torch.zeros(3, 7))


@pytest.mark.parametrize("name", ["hand", "third_party"])
def test_scaled_link_kinematics(name: str, third_party) -> None:
    """Local-frame FK equals the spatial PoE at unit scale; a global scale s scales every point."""
    skel = skeletons.load(name if name == "hand" else third_party)
    q = _random_q(skel, 16, seed=11)
    ones = torch.ones(16, len(skel.link_names), dtype=torch.float64)
    root = lie.exp(torch.randn(16, 6, dtype=torch.float64))
    assert (skel.fk_links_scaled(q, ones, root) - skel.fk_links(q, root)).abs().max() < 1e-12
    if name == "hand":  # no prismatic joint, so a uniform scale is a similarity
        big = skel.fk_links_scaled(q, 1.3 * ones)[..., :3, 3]
        assert (big - 1.3 * skel.fk_links(q)[..., :3, 3]).abs().max() < 1e-12
