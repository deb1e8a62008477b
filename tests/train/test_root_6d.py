"""para's 6D root (``root_rotation=6d``): the rotation from two vectors, the pose it makes, and seq on top of it."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

import skeletons
from skeletons.lie import exp
from train.config import resolve
from train.models import Para, Seq, canonical_home, rotation_6d


def test_rotation_6d_recovers_a_rotation_from_its_first_two_columns() -> None:
    rots = Rotation.random(50, random_state=3)
    mats = torch.from_numpy(rots.as_matrix())
    cols = torch.cat([mats[..., 0], mats[..., 1]], -1)
    assert torch.allclose(rotation_6d(cols), mats, atol=1e-12)
    # any two independent vectors: a rotation whose first column is the first vector's direction
    a = torch.randn(50, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    r = rotation_6d(a)
    assert torch.allclose(r.transpose(-1, -2) @ r, torch.eye(3, dtype=torch.float64).expand(50, 3, 3), atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(50, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(r[..., 0], a[:, :3] / a[:, :3].norm(dim=-1, keepdim=True), atol=1e-12)


def _para_6d(obj: str) -> Para:
    return Para(resolve(obj, "para", "tiny", ["root_rotation=6d"]), skeletons.load(obj), 300.0)


def test_a_6d_root_starts_at_home_and_moves_the_whole_body_rigidly() -> None:
    para = _para_6d("fish")
    image = torch.rand(2, 1, 32, 32)
    home = canonical_home(skeletons.load("fish"), 300.0)
    with torch.no_grad():
        assert torch.equal(para(image), home.expand(2, -1, -1))
        rot = Rotation.from_rotvec([0.3, -2.9, 0.4])  # near a half turn, where a rotation vector wraps
        m = rot.as_matrix()
        bias = torch.zeros_like(para.head.bias)
        bias[:6] = torch.tensor(np.concatenate([m[:, 0], m[:, 1]]), dtype=torch.float32) - para.identity_6d
        bias[6:9] = torch.tensor([0.1, -0.2, 0.05])
        para.head.bias.copy_(bias)
        out = para(image)[0].double()
    expected = torch.from_numpy(rot.apply(home.double().numpy())) + torch.tensor([0.1, -0.2, 0.05], dtype=torch.float64)
    assert torch.allclose(out, expected, atol=1e-5)


def test_a_6d_roots_twists_are_the_logarithms_its_seq_starts_from() -> None:
    para = _para_6d("mouse")
    torch.nn.init.normal_(para.head.weight, std=0.05)
    torch.nn.init.normal_(para.head.bias, std=0.3)
    image = torch.rand(3, 1, 32, 32)
    cfg = resolve("mouse", "seq", "tiny", ["root_rotation=6d"])
    seq = Seq(cfg, skeletons.load("mouse"), 300.0, para)
    with torch.no_grad():
        local = para.local(image)
        assert torch.allclose(exp(para.twists(image)), local, atol=1e-5)
        assert torch.equal(seq.initial(torch.nn.functional.interpolate(image, scale_factor=cfg.seq.upsample)), local)
        assert torch.allclose(seq(torch.nn.functional.interpolate(image, scale_factor=cfg.seq.upsample),
                                  torch.tensor([[0.0, 0.0, 800.0]] * 3), upto=0), para(image), atol=1e-6)
