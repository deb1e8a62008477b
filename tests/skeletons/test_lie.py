"""SE(3) maps against scipy's matrix exponential and Frechet derivative."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import torch

from skeletons import lie


def _twists_at(norms: list[float], n_each: int = 8, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    out = []
    for r in norms:
        axis = rng.normal(size=(n_each, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        nu = rng.normal(size=(n_each, 3))
        out.append(np.concatenate([r * axis, nu], 1))
    return torch.tensor(np.concatenate(out))


RANDOM = torch.tensor(np.random.default_rng(1).normal(scale=1.2, size=(200, 6)))
SPECIAL = _twists_at([0.0, 1e-9, 1e-4, 0.299999, 0.3, math.pi - 1e-6])


@pytest.mark.parametrize("xi", [RANDOM, SPECIAL], ids=["random", "special-norms"])
def test_exp_equals_expm_of_hat(xi: torch.Tensor) -> None:
    ours = lie.exp(xi).numpy()
    ref = np.stack([scipy.linalg.expm(h) for h in lie.hat(xi).numpy()])
    assert np.abs(ours - ref).max() < 1e-10


def test_exp_float32_close_to_float64() -> None:
    xi = torch.cat([RANDOM, SPECIAL])
    diff = (lie.exp(xi.float()).double() - lie.exp(xi)).abs().max().item()
    assert diff < 5e-6


def test_exp_is_batched_over_leading_dims() -> None:
    xi = RANDOM[:24].reshape(2, 3, 4, 6)
    assert torch.equal(lie.exp(xi).reshape(24, 4, 4), lie.exp(RANDOM[:24]))


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-10), (torch.float32, 1e-5)])
def test_log_inverts_exp(dtype: torch.dtype, tol: float) -> None:
    norms = [0.0, 1e-9, 1e-4, 0.1, 0.3, 1.0, 2.5, math.pi - 1e-3, math.pi - 1e-6]
    xi = _twists_at(norms, seed=3).to(dtype)
    back = lie.log(lie.exp(xi))
    assert (back - xi).abs().max().item() < tol


def test_exp_inverts_log_on_random_transforms() -> None:
    g = lie.exp(torch.tensor(np.random.default_rng(5).normal(scale=2.0, size=(300, 6))))
    assert (lie.exp(lie.log(g)) - g).abs().max().item() < 1e-9
    assert lie.log(g)[:, :3].norm(dim=-1).max().item() <= math.pi + 1e-12


def test_exp_gradcheck() -> None:
    xi = torch.cat([RANDOM[:6], SPECIAL[::7]]).clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lie.exp, (xi,), eps=1e-6, atol=1e-6)


def test_exp_gradient_matches_frechet_derivative() -> None:
    """d exp / d xi_j equals scipy's Frechet derivative of expm in direction hat(e_j)."""
    xi = torch.cat([RANDOM[:4], SPECIAL[:8]])
    jac = torch.autograd.functional.jacobian(lambda x: lie.exp(x).sum(0), xi)  # (4, 4, N, 6)
    for n in range(xi.shape[0]):
        a = lie.hat(xi[n]).numpy()
        for j in range(6):
            e = lie.hat(torch.eye(6, dtype=torch.float64)[j]).numpy()
            ref = scipy.linalg.expm_frechet(a, e, compute_expm=False)
            assert np.abs(jac[:, :, n, j].numpy() - ref).max() < 1e-8


def test_hat_vee_skew() -> None:
    xi = RANDOM[:10]
    assert torch.equal(lie.vee(lie.hat(xi)), xi)
    w, v = RANDOM[:10, :3], RANDOM[10:20, :3]
    assert torch.allclose((lie.skew(w) @ v[..., None])[..., 0], torch.cross(w, v, dim=-1))


@pytest.mark.parametrize("fn,shape", [(lie.exp, (3, 5)), (lie.hat, (4,)), (lie.log, (3, 3)), (lie.vee, (4, 3))])
def test_bad_shapes_raise_value_error(fn, shape) -> None:
    with pytest.raises(ValueError, match="expected shape"):
        fn(torch.zeros(shape))


def test_skew_is_exactly_the_entrywise_matrix_with_its_gradients() -> None:
    """skew is a product with a 0/+-1 basis (fewer ONNX ops); each entry must still be exactly +-w_i
    or 0, and its gradient the entrywise one, so that training takes the same path bit for bit."""
    w = (torch.randn(64, 21, 3, dtype=torch.float32, generator=torch.Generator().manual_seed(4)) * 3).requires_grad_()
    z = torch.zeros_like(w[..., 0])
    w1, w2, w3 = w.unbind(-1)
    rows = [torch.stack(r, -1) for r in ((z, -w3, w2), (w3, z, -w1), (-w2, w1, z))]
    explicit = torch.stack(rows, -2)
    g = torch.randn(64, 21, 3, 3, generator=torch.Generator().manual_seed(5))
    assert torch.equal(lie.skew(w), explicit)
    assert torch.equal(torch.autograd.grad(lie.skew(w), w, g)[0], torch.autograd.grad(explicit, w, g)[0])
