"""Foreground against a background with sensor noise: a body is one blob at its place, speckle is none."""

from __future__ import annotations

import numpy as np

from infer.foreground import Foreground, auto_stride, background_and_noise
from synth.camera import Intrinsics

K = Intrinsics(365.0, 365.0, 256.0, 212.0, 512, 424)  # Kinect v2
FLOOR = 900.0


def _frames(n: int, rng: np.random.Generator, sigma: float = 3.0, box: tuple[int, int] | None = None) -> np.ndarray:
    """Floor frames (n, 424, 512) with noise and 1% flying pixels; ``box``: a 30 mm tall body at (u, v) in all."""
    f = FLOOR + rng.normal(0, sigma, (n, K.height, K.width))
    fly = rng.random(f.shape) < 0.01
    f[fly] -= rng.uniform(50, 300, fly.sum())
    if box is not None:
        u, v = box
        f[:, v - 8 : v + 8, u - 20 : u + 20] = FLOOR - 30 + rng.normal(0, sigma, (n, 16, 40))
    return f.astype(np.uint16)


def test_a_body_is_one_blob_at_its_place_and_speckle_is_none() -> None:
    rng = np.random.default_rng(0)
    bg, noise = background_and_noise(_frames(24, rng))
    assert abs(float(np.median(noise)) - 3.0) < 0.5  # the interquartile sigma of 3 mm noise
    fg = Foreground(K, 150.0, bg, noise)
    assert fg.stride == auto_stride(K, 150.0, bg) == 2  # 150 mm at 0.9 m is 61 px: 24 cells at stride 2
    empty = _frames(4, rng)
    for d, m in zip(empty, fg.masks(empty), strict=True):
        assert fg.blobs(d, m)[1] == []  # speckle and flying pixels: no blob
    body = _frames(4, rng, box=(300, 150))
    for d, m in zip(body, fg.masks(body), strict=True):
        _, keep = fg.blobs(d, m)
        assert len(keep) == 1
        (_, (u, v), z) = keep[0]
        assert abs(u * fg.stride - 300) < 3 and abs(v * fg.stride - 150) < 3 and abs(z - (FLOOR - 30)) < 3
