"""Depth-sensor noise on a clean rendered depth image (metres, 0 = no return).

Structured light (PrimeSense, Kinect v1): axial noise growing with distance and with the angle
between ray and surface normal (Nguyen, Izadi and Lovell, 3DIMPVT 2012), lateral jitter at
edges, disparity quantisation, projector shadows beside depth edges, dropout at grazing angles
and random holes. Light field: blurred, coarsely quantised, little dropout. ``px_scale`` is
image pixels per sensor pixel, so a crop rendered at another resolution gets sensor-sized effects.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from synth.camera import Intrinsics
from synth.settings import Noise


def ray_angle(depth: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Angle (radians) between each pixel's viewing ray and its surface normal; 0 where unknown.

    For P(u, v) = z(u, v) r(u, v) with r = ((u - cx)/fx, (v - cy)/fy, 1), the normal P_u x P_v is
    parallel to n = (-fx z_u, -fy z_v, fx z_u r_x + fy z_v r_y + z) and n . r = z, so
    cos(angle) = z / (|n| |r|): no 3D points needed.
    """
    z = depth.astype(np.float32)
    zv, zu = np.gradient(z)
    h, w = z.shape
    rx = ((np.arange(w, dtype=np.float32) - k.cx) / k.fx)[None, :]
    ry = ((np.arange(h, dtype=np.float32) - k.cy) / k.fy)[:, None]
    a, b = k.fx * zu, k.fy * zv
    c = a * rx + b * ry + z
    cos = z / np.sqrt((a * a + b * b + c * c) * (rx * rx + ry * ry + 1) + 1e-20)
    return np.where(z > 0, np.arccos(np.clip(cos, 0, 1)), 0).astype(np.float32)


def projector_shadow(depth: np.ndarray, focal: float, baseline: float, px_scale: float) -> np.ndarray:
    """Pixels the projector (``baseline`` to the camera's right) cannot light: background just right
    of a nearer surface, for a width of ``f b (1/z_near - 1/z_far)`` sensor pixels."""
    valid = depth > 0
    z = np.where(valid, depth, np.inf)
    shadow = np.zeros(depth.shape, bool)
    max_w = int(math.ceil(px_scale * focal * baseline * (1 / max(z.min(), 1e-3) - 1 / max(depth.max(), 1e-3))))
    for k in range(1, min(max_w, 48) + 1):
        fg = np.full_like(z, np.inf)
        fg[:, k:] = z[:, :-k]
        width = px_scale * focal * baseline * (1 / fg - 1 / z)
        shadow |= valid & (fg < z - 0.005) & (width >= k)
    return shadow


def _holes(shape: tuple[int, int], rng: np.random.Generator, blobs: float, px_scale: float) -> np.ndarray:
    """Small elliptic holes, a Poisson number of them."""
    mask = np.zeros(shape, bool)
    for _ in range(rng.poisson(blobs)):
        c = (int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0])))
        axes = tuple(max(1, int(px_scale * rng.uniform(1, 4))) for _ in range(2))
        holder = np.zeros(shape, np.uint8)
        cv2.ellipse(holder, c, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        mask |= holder.astype(bool)
    return mask


@lru_cache(maxsize=8)
def _grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
    return gx, gy


def _lateral(depth: np.ndarray, rng: np.random.Generator, sigma_px: float) -> np.ndarray:
    """Each pixel takes the depth of a neighbour displaced by N(0, sigma_px): ragged edges."""
    h, w = depth.shape
    gx, gy = _grid(h, w)
    d = rng.standard_normal((2, h, w), dtype=np.float32) * np.float32(sigma_px)
    return cv2.remap(depth, gx + d[0], gy + d[1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def apply_noise(depth: np.ndarray, k: Intrinsics, p: Noise, rng: np.random.Generator, px_scale: float = 1.0) -> np.ndarray:
    """A noisy copy of ``depth`` (H, W) float metres, 0 = no return."""
    if p.model == "none":
        return depth.astype(np.float32)
    if p.model not in ("structured_light", "light_field"):
        raise ValueError(f"noise.model is {p.model!r}, expected structured_light, light_field or none")
    z = depth.astype(np.float32)
    valid = z > 0
    angle = ray_angle(z, k)
    a, b, c = p.axial
    zc = np.maximum(z, 1e-3)
    sigma = a + b * (zc - c) ** 2 + 0.0001 / np.sqrt(zc) * angle**2 / np.maximum(np.float32(np.pi / 2) - angle, 1e-2) ** 2
    if p.blur_px > 0:
        smooth = cv2.GaussianBlur(z, (0, 0), p.blur_px * px_scale)
        weight = cv2.GaussianBlur(valid.astype(np.float32), (0, 0), p.blur_px * px_scale)
        z = np.where(valid, smooth / np.maximum(weight, 1e-6), 0).astype(np.float32)
    z = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
    drop = ~valid
    if p.shadow:
        drop |= projector_shadow(depth, p.sensor_focal, p.baseline, px_scale)
    ramp = np.clip((np.degrees(angle) - p.grazing_deg) / max(90 - p.grazing_deg, 1e-3), 0, 1)
    drop |= rng.random(z.shape, dtype=np.float32) < np.maximum(ramp, p.dropout)
    drop |= _holes(z.shape, rng, p.blobs, px_scale)
    z = np.where(drop, 0, z).astype(np.float32)
    if p.lateral_px > 0:
        z = _lateral(z, rng, p.lateral_px * px_scale)
    if p.disparity_step > 0 and p.model == "structured_light":
        fb = p.sensor_focal * p.baseline
        disparity = np.round(fb / np.maximum(z, 1e-6) / p.disparity_step) * p.disparity_step
        z = np.where(z > 0, fb / np.maximum(disparity, 1e-9), 0)
    if p.step > 0:
        z = np.round(z / p.step) * p.step
    z = np.where((z < p.range[0]) | (z > p.range[1]), 0, z)
    return z.astype(np.float32)
