"""SE(3) Lie-group maps between twists in R^6 and 4x4 rigid transforms (paper Eqs. 1-3).

A twist is ``xi = (omega, nu)``: rotation part first, then translation part. All functions are
batched over any leading dimensions, work in float32 and float64, and are differentiable with
finite gradients everywhere, including at ``omega = 0``.
"""

from __future__ import annotations

import math

import torch

# Below this |omega| the closed forms lose precision (float32 cancellation in theta - sin theta);
# the Taylor series used instead are exact to float64 round-off up to here.
_SMALL = 0.3
# Within this distance of pi, log takes the rotation axis from the symmetric part of R.
_NEAR_PI = 1e-2


def _check_last(x: torch.Tensor, size: int, name: str) -> None:
    if x.shape[-1:] != (size,):
        raise ValueError(f"{name}: expected shape (..., {size}), got {tuple(x.shape)}")


def skew(w: torch.Tensor) -> torch.Tensor:
    """Skew-symmetric matrix of vectors: (..., 3) -> (..., 3, 3), ``skew(w) @ v == w x v``.

    One product with a constant 0/+-1 basis: every entry is one exact product, so the values (and
    gradients) are those of stacking the entries, in 2 ONNX ops instead of 24 (a batch-1 seq stage
    is small ops)."""
    _check_last(w, 3, "skew")
    flat = w @ _constant("skew", w)
    return flat.reshape(-1, 3, 3) if w.dim() == 2 else flat.reshape(*w.shape[:-1], 3, 3)  # -1: no shape ops in ONNX


def hat(xi: torch.Tensor) -> torch.Tensor:
    """Twist to its se(3) matrix (paper Eq. 1): (..., 6) -> (..., 4, 4)."""
    _check_last(xi, 6, "hat")
    top = torch.cat([skew(xi[..., :3]), xi[..., 3:, None]], -1)  # (..., 3, 4)
    bottom = torch.zeros_like(top[..., :1, :])
    return torch.cat([top, bottom], -2)


def vee(m: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`hat` on se(3) matrices: (..., 4, 4) -> (..., 6)."""
    if m.shape[-2:] != (4, 4):
        raise ValueError(f"vee: expected shape (..., 4, 4), got {tuple(m.shape)}")
    w = torch.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], -1)
    return torch.cat([w, m[..., :3, 3]], -1)


def _series(theta2: torch.Tensor, coeffs: tuple[float, ...]) -> torch.Tensor:
    """Horner evaluation of sum_k coeffs[k] * theta2**k."""
    out = torch.full_like(theta2, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        out = out * theta2 + c
    return out


_CONSTANTS = {  # name -> its values, built once per dtype and device by _constant
    "taylor": lambda: [[(-1) ** k / math.factorial(2 * k + j + 1) for k in range(SERIES_TERMS)] for j in range(3)],
    "eye3": lambda: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    "bottom": lambda: [[0.0] * 4] * 3 + [[0.0, 0.0, 0.0, 1.0]],  # added to a (3, 4) block padded to (4, 4): a rigid transform
    "pad": lambda: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]],  # (3, 4) -> (4, 4), a zero row below
    "skew": lambda: [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]],  # w -> skew(w), row-major
}
_CACHE: dict[tuple[str, torch.dtype, torch.device], torch.Tensor] = {}
SERIES_TERMS = 12  # Taylor terms kept ("taylor"): exp_bounded's float64 round-off at |omega|^2 = 3 (the 13th: 3e-20)
BOUNDED_TERMS = {torch.float32: 7, torch.float16: 5, torch.bfloat16: 4}  # ... its terms per dtype (float32's 8th: 2e-9)


def _constant(name: str, like: torch.Tensor) -> torch.Tensor:
    """A constant of :data:`_CONSTANTS` in ``like``'s dtype and on its device, made once: "taylor"
    (3, :data:`SERIES_TERMS`) holds the Taylor coefficients in theta2 of sin t / t, (1 - cos t) / t^2 and
    (t - sin t) / t^3 (row j, term k: (-1)^k / (2k + j + 1)!). A batch-1 seq stage's time goes to
    small ops like building these."""
    key = (name, like.dtype, like.device)
    if key not in _CACHE:
        _CACHE[key] = torch.tensor(_CONSTANTS[name](), dtype=like.dtype, device=like.device)
    return _CACHE[key]


def _series3(theta2: torch.Tensor, terms: int) -> torch.Tensor:
    """The Taylor series of sin t / t, (1 - cos t) / t^2 and (t - sin t) / t^3 in ``theta2`` (...,)
    -> (..., 3), their first ``terms`` terms evaluated together by Horner's rule (one op per term)."""
    co = _constant("taylor", theta2)
    x = theta2[..., None]
    series = co[:, terms - 1] * x + co[:, terms - 2]
    for k in range(terms - 3, -1, -1):
        series = series * x + co[:, k]
    return series


def _coefficients(theta2: torch.Tensor) -> torch.Tensor:
    """(a, b, c) (..., 3) = sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3, safe at t = 0: the closed
    forms, or below ``_SMALL`` their Taylor series (6 terms: float64 round-off up to there)."""
    small = theta2 < _SMALL**2
    t2 = torch.where(small, torch.ones_like(theta2), theta2)  # keeps the closed forms finite
    t = torch.sqrt(t2)
    sin_t = torch.sin(t)
    closed = torch.stack([sin_t / t, (1 - torch.cos(t)) / t2, (t - sin_t) / (t2 * t)], -1)
    return torch.where(small[..., None], _series3(theta2, 6), closed)


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula: (..., 3) axis-angle -> (..., 3, 3) rotation matrix."""
    _check_last(w, 3, "so3_exp")
    a, b = _coefficients((w * w).sum(-1))[..., :2, None, None].unbind(-3)
    k = skew(w)
    eye = torch.eye(3, dtype=w.dtype, device=w.device)
    return eye + a * k + b * (k @ k)


def exp(xi: torch.Tensor) -> torch.Tensor:
    """Exponential map of twists (paper Eq. 3): (..., 6) -> (..., 4, 4) in SE(3).

    ``R = I + a W + b W^2`` (Rodrigues) and ``t = A nu`` with ``A = I + b W + c W^2``, where
    ``W = skew(omega)``, ``a = sin t / t``, ``b = (1 - cos t) / t^2``, ``c = (t - sin t) / t^3``
    and ``t = |omega|``. For ``t < 0.3`` the coefficients come from their Taylor series, so
    ``omega = 0`` (pure translation) is exact and gradients stay finite.
    Round trip: ``log(exp(xi)) == xi`` for ``|omega| < pi``.
    """
    _check_last(xi, 6, "exp")
    w = xi[..., :3]
    return _rigid(xi, _coefficients((w * w).sum(-1)))


def exp_bounded(xi: torch.Tensor) -> torch.Tensor:
    """:func:`exp` of twists with ``|omega|^2 <= 3`` (a seq stage's motion, each component tanh-bounded
    to 1 rad): the coefficients from their Taylor series alone, without the closed forms and the branch
    between them, to the dtype's round-off (:data:`BOUNDED_TERMS`; float64: :data:`SERIES_TERMS`). Beyond
    the bound the series still converges, less exactly (float32 at ``|omega|^2 = 10``: 8e-6). A third of
    exp's ONNX ops: a batch-1 seq stage's time goes to small ops."""
    _check_last(xi, 6, "exp_bounded")
    w = xi[..., :3]
    return _rigid(xi, _series3((w * w).sum(-1), BOUNDED_TERMS.get(xi.dtype, SERIES_TERMS)))


def _rigid(xi: torch.Tensor, coefficients: torch.Tensor) -> torch.Tensor:
    """The transform (..., 4, 4) of twists (..., 6) given their (a, b, c) (..., 3) (see :func:`exp`)."""
    a, b, c = coefficients[..., None, None].unbind(-3)  # each (..., 1, 1), to scale matrices
    k = skew(xi[..., :3])
    k2 = k @ k
    eye = _constant("eye3", xi)
    rot = eye + a * k + b * k2
    jac = eye + b * k + c * k2
    top = torch.cat([rot, jac @ xi[..., 3:, None]], -1)
    return _constant("pad", xi) @ top + _constant("bottom", xi)  # the last row (0, 0, 0, 1), without a Pad's shape ops


def so3_log(rot: torch.Tensor) -> torch.Tensor:
    """Logarithm of rotations: (..., 3, 3) -> (..., 3) axis-angle with angle in [0, pi].

    The angle comes from ``atan2`` (accurate near 0 and pi); near pi, where the antisymmetric
    part vanishes, the axis is read from the symmetric part and its sign from the antisymmetric one.
    """
    if rot.shape[-2:] != (3, 3):
        raise ValueError(f"so3_log: expected shape (..., 3, 3), got {tuple(rot.shape)}")
    anti = torch.stack(
        [rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0], rot[..., 1, 0] - rot[..., 0, 1]], -1
    )  # 2 sin(t) * axis
    cos_t = (rot[..., 0, 0] + rot[..., 1, 1] + rot[..., 2, 2] - 1) / 2
    sin_t = torch.linalg.vector_norm(anti, dim=-1) / 2
    theta = torch.atan2(sin_t, cos_t)
    small = theta < 1e-3  # t / (2 sin t) has no cancellation, only the 0/0 at t = 0
    theta_safe = torch.where(small, torch.ones_like(theta), theta)
    scale = torch.where(
        small,
        _series(theta**2, (0.5, 1 / 12, 7 / 720)),  # t / (2 sin t)
        theta_safe / (2 * torch.sin(theta_safe)).clamp_min(torch.finfo(rot.dtype).tiny),
    )
    w = scale[..., None] * anti
    near_pi = theta > math.pi - _NEAR_PI
    if bool(near_pi.any()):
        # (R + R^T)/2 = cos t I + (1 - cos t) u u^T
        sym = (rot + rot.transpose(-1, -2)) / 2 - cos_t[..., None, None] * torch.eye(3, dtype=rot.dtype, device=rot.device)
        uu = sym / (1 - cos_t)[..., None, None]
        col = torch.diagonal(uu, dim1=-2, dim2=-1).argmax(-1)
        u = torch.take_along_dim(uu, col[..., None, None].expand(*uu.shape[:-1], 1), -1)[..., 0]
        u = u / torch.linalg.vector_norm(u, dim=-1, keepdim=True)
        sign = torch.where((u * anti).sum(-1) < 0, -1.0, 1.0).to(rot.dtype)
        w = torch.where(near_pi[..., None], (sign * theta)[..., None] * u, w)
    return w


def log(g: torch.Tensor) -> torch.Tensor:
    """Logarithm of rigid transforms: (..., 4, 4) -> (..., 6) twists with ``|omega| <= pi``.

    ``nu = A^-1 t`` with ``A^-1 = I - W/2 + (1/t^2) (1 - t sin t / (2 (1 - cos t))) W^2``
    (series below 0.3). Round trip: ``exp(log(g)) == g`` for every g in SE(3).
    """
    if g.shape[-2:] != (4, 4):
        raise ValueError(f"log: expected shape (..., 4, 4), got {tuple(g.shape)}")
    w = so3_log(g[..., :3, :3])
    theta2 = (w * w).sum(-1)
    small = theta2 < _SMALL**2
    t2 = torch.where(small, torch.ones_like(theta2), theta2)
    t = torch.sqrt(t2)
    d_closed = (1 - t * torch.sin(t) / (2 * (1 - torch.cos(t)))) / t2
    d = torch.where(small, _series(theta2, (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600)), d_closed)
    k = skew(w)
    eye = torch.eye(3, dtype=g.dtype, device=g.device)
    jac_inv = eye - k / 2 + d[..., None, None] * (k @ k)
    nu = (jac_inv @ g[..., :3, 3:])[..., 0]
    return torch.cat([w, nu], -1)


def inverse(g: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid transforms (..., 4, 4): ``(R^T, -R^T t)``, rigid to the last bit of R."""
    rt = g[..., :3, :3].transpose(-1, -2)
    top = torch.cat([rt, -(rt @ g[..., :3, 3:])], -1)
    return torch.cat([top, g[..., 3:, :]], -2)


def transform_points(g: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Apply transforms to points: g (..., 4, 4), x (..., 3) -> (..., 3)."""
    return (g[..., :3, :3] @ x[..., None])[..., 0] + g[..., :3, 3]
