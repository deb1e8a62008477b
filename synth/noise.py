"""Depth-sensor noise on a clean rendered depth image (metres, 0 = no return), one model per kind.

Structured light (PrimeSense, Kinect v1): axial noise growing with distance and with the angle
between ray and surface normal (Nguyen, Izadi and Lovell, 3DIMPVT 2012), lateral jitter at
edges, disparity quantisation, projector shadows beside depth edges, dropout at grazing angles
and random holes. Light field: blurred, coarsely quantised, little dropout. Time of flight
(Kinect v2): noise growing slowly (linearly) with depth, flying pixels that mix foreground and
background depth at edges, multipath pushing concave corners away, dropout on dark patches and at
grazing angles. Active stereo (RealSense D4xx): depth from disparity with sub-pixel noise (sigma
growing with z^2), nearer surfaces fattened over farther ones, holes where the second imager is
occluded, and an invalid band at the left edge. ``px_scale`` is image pixels per sensor pixel, so a
crop rendered at another resolution gets sensor-sized effects; ``frame_u0`` is the frame column of
the image's column 0 (crops), for effects tied to the frame.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
from scipy.special import ndtri

from synth.camera import Intrinsics
from synth.settings import Noise


def _minmod_gradient(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d/dv, d/du) taking, per pixel, the smaller of the one-sided differences: at a depth step
    the flat side's slope, not the step's."""
    out = []
    for t in (z, z.T):  # rows, then columns (as rows of the transpose)
        d = t[1:] - t[:-1]
        g = np.empty_like(t)
        g[0], g[-1] = d[0], d[-1]
        back, fwd = d[:-1], d[1:]
        g[1:-1] = np.where(np.abs(back) < np.abs(fwd), back, fwd)
        out.append(g)
    return out[0], out[1].T


def ray_angle(depth: np.ndarray, k: Intrinsics, edge_aware: bool = False) -> np.ndarray:
    """Angle (radians) between each pixel's viewing ray and its surface normal; 0 where unknown.
    ``edge_aware``: slopes from the smoother side (a depth step is no grazing surface).

    For P(u, v) = z(u, v) r(u, v) with r = ((u - cx)/fx, (v - cy)/fy, 1), the normal P_u x P_v is
    parallel to n = (-fx z_u, -fy z_v, fx z_u r_x + fy z_v r_y + z) and n . r = z, so
    cos(angle) = z / (|n| |r|): no 3D points needed.
    """
    z = depth.astype(np.float32, copy=False)
    zv, zu = _minmod_gradient(z) if edge_aware else np.gradient(z)
    h, w = z.shape
    rx = ((np.arange(w, dtype=np.float32) - np.float32(k.cx)) / np.float32(k.fx))[None, :]
    ry = ((np.arange(h, dtype=np.float32) - np.float32(k.cy)) / np.float32(k.fy))[:, None]
    a, b = zu * np.float32(k.fx), zv * np.float32(k.fy)
    c = a * rx
    c += b * ry
    c += z
    n2 = a * a
    n2 += b * b
    n2 += c * c
    n2 *= rx * rx + ry * ry + 1
    n2 += np.float32(1e-20)
    cos = z / np.sqrt(n2)
    angle = np.arccos(np.clip(cos, 0, 1, out=cos))
    angle[z <= 0] = 0
    return angle


def projector_shadow(depth: np.ndarray, focal: float, baseline: float, px_scale: float) -> np.ndarray:
    """Pixels the projector (``baseline`` to the camera's right) cannot light: background just right
    of a nearer surface, for a width of ``f b (1/z_near - 1/z_far)`` sensor pixels.

    With disparity D = px_scale f b / z (image pixels), pixel j is shadowed by a pixel i < j when
    D_i - (j - i) >= D_j, i.e. when the running maximum of D_i + i left of j reaches D_j + j: one pass.
    """
    valid = depth > 0
    disparity = np.where(valid, px_scale * focal * baseline / np.maximum(depth, 1e-6), -np.inf)
    e = disparity + np.arange(depth.shape[1], dtype=np.float32)[None, :]
    before = np.full_like(e, -np.inf)
    before[:, 1:] = np.maximum.accumulate(e, axis=1)[:, :-1]
    return valid & (before >= e)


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
    """Each pixel takes the depth of a neighbour displaced by ``sigma_px`` rms per axis (uniform,
    a fifth of the cost of Gaussian draws; nearest-neighbour lookup rounds either): ragged edges."""
    h, w = depth.shape
    gx, gy = _grid(h, w)
    d = (rng.random((2, h, w), dtype=np.float32) - np.float32(0.5)) * np.float32(math.sqrt(12) * sigma_px)
    return cv2.remap(depth, gx + d[0], gy + d[1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def _axial_angle(z: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """The grazing-angle part of axial noise (Nguyen et al.), metres."""
    return 0.0001 / np.sqrt(np.maximum(z, 1e-3)) * angle**2 / np.maximum(np.float32(np.pi / 2) - angle, 1e-2) ** 2


def _dropout(z: np.ndarray, angle: np.ndarray, p: Noise, rng: np.random.Generator, px_scale: float) -> np.ndarray:
    """Grazing-angle ramp, isolated pixels and small blobs: the mask of lost pixels."""
    g = math.radians(p.grazing_deg)
    ramp = np.clip((angle - np.float32(g)) * np.float32(1 / max(math.pi / 2 - g, 1e-5)), 0, 1)
    drop = rng.random(z.shape, dtype=np.float32) < np.maximum(ramp, p.dropout)
    return drop | _holes(z.shape, rng, p.blobs, px_scale)


def _structured(depth: np.ndarray, k: Intrinsics, p: Noise, rng: np.random.Generator, px_scale: float,
                model: str) -> np.ndarray:
    """Structured light (and light field, which blurs and steps instead of quantising disparity)."""
    z = depth.astype(np.float32)
    valid = z > 0
    angle = ray_angle(z, k)
    a, b, c = p.axial
    zc = np.maximum(z, 1e-3)
    sigma = a + b * (zc - c) ** 2 + _axial_angle(zc, angle)
    if p.blur_px > 0:
        smooth = cv2.GaussianBlur(z, (0, 0), p.blur_px * px_scale)
        weight = cv2.GaussianBlur(valid.astype(np.float32), (0, 0), p.blur_px * px_scale)
        z = np.where(valid, smooth / np.maximum(weight, 1e-6), 0).astype(np.float32)
    z = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
    drop = ~valid
    if p.shadow:
        drop |= projector_shadow(depth, p.sensor_focal, p.baseline, px_scale)
    drop |= _dropout(z, angle, p, rng, px_scale)
    z = np.where(drop, 0, z).astype(np.float32)
    if p.lateral_px > 0:
        z = _lateral(z, rng, p.lateral_px * px_scale)
    if p.disparity_step > 0 and model == "structured_light":
        fb = p.sensor_focal * p.baseline
        disparity = np.round(fb / np.maximum(z, 1e-6) / p.disparity_step) * p.disparity_step
        z = np.where(z > 0, fb / np.maximum(disparity, 1e-9), 0)
    if p.step > 0:
        z = np.round(z / p.step) * p.step
    return z


def depth_edges(depth: np.ndarray, jump: float, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Valid pixels within ``reach`` pixels (4 directions) of a valid neighbour ``jump`` or more away:
    the mask (H, W) and, per pixel, the depth across the largest such step (0 elsewhere)."""
    z = depth.astype(np.float32)
    r, (h, w) = reach, z.shape
    p = np.pad(z, r)  # zeros outside: never an edge
    dh = (np.abs(p[:, r:] - p[:, :-r]) >= jump) & (p[:, r:] > 0) & (p[:, :-r] > 0)  # with the pixel r to the right
    dv = (np.abs(p[r:] - p[:-r]) >= jump) & (p[r:] > 0) & (p[:-r] > 0)  # with the pixel r below
    mask = dh[r:r + h, r:r + w] | dh[r:r + h, :w] | dv[r:r + h, r:r + w] | dv[:h, r:r + w]
    other = np.zeros_like(z)
    vs, us = np.nonzero(mask)  # edges are sparse: find the largest step only there
    cands = np.stack([p[vs + r, us], p[vs + r, us + 2 * r], p[vs, us + r], p[vs + 2 * r, us + r]])  # left right up down
    steps = np.where(cands > 0, np.abs(cands - z[vs, us]), 0)
    other[vs, us] = cands[steps.argmax(0), np.arange(len(vs))]
    return mask, other


def flying_pixels(depth: np.ndarray, p: Noise, rng: np.random.Generator, px_scale: float) -> np.ndarray:
    """Time of flight at depth edges: a fraction ``p.flying`` of edge pixels returns a mix
    w z + (1 - w) z_across, w ~ U(0, 1), as a pixel that sees both surfaces does."""
    mask, across = depth_edges(depth, p.flying_jump, max(1, int(round(px_scale))))
    vs, us = np.nonzero(mask)
    fly = rng.random(len(vs)) < p.flying
    vs, us = vs[fly], us[fly]
    w = rng.random(len(vs)).astype(np.float32)
    out = depth.astype(np.float32, copy=True)
    out[vs, us] = w * depth[vs, us] + (1 - w) * across[vs, us]
    return out


def multipath(depth: np.ndarray, gain: float, px_scale: float) -> np.ndarray:
    """Time of flight in concave corners: light bouncing off a nearby wall lengthens the path, so a
    pixel farther than its surroundings (a floor beside a wall) reads ``gain`` x that excess farther,
    at most 5 cm x gain."""
    valid = (depth > 0).astype(np.float32)
    size = (2 * int(round(5.0 * px_scale)) + 1,) * 2  # a box about as wide as a Gaussian of 5 px
    mean = cv2.blur(depth.astype(np.float32), size) / np.maximum(cv2.blur(valid, size), 1e-6)
    return np.where(depth > 0, depth + gain * np.clip(depth - mean, 0, 0.05), 0).astype(np.float32)


def smooth_field(shape: tuple[int, int], rng: np.random.Generator, cell_px: float) -> np.ndarray:
    """A smooth N(0, 1)-like random field with features about ``cell_px`` pixels across."""
    h, w = shape
    gh, gw = max(2, int(math.ceil(h / cell_px)) + 1), max(2, int(math.ceil(w / cell_px)) + 1)
    coarse = rng.standard_normal((gh, gw), dtype=np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def _tof(depth: np.ndarray, k: Intrinsics, p: Noise, rng: np.random.Generator, px_scale: float) -> np.ndarray:
    """Kinect v2: flying pixels, multipath, linear axial noise, dark-patch and grazing dropout."""
    valid = depth > 0
    angle = ray_angle(depth, k, edge_aware=True)
    z = flying_pixels(depth.astype(np.float32), p, rng, px_scale)
    if p.multipath > 0:
        z = multipath(z, p.multipath, px_scale)
    sigma = p.tof_axial[0] + p.tof_axial[1] * z + _axial_angle(z, angle)
    z = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
    drop = ~valid | _dropout(z, angle, p, rng, px_scale)
    if p.dark > 0:
        drop |= smooth_field(z.shape, rng, 24 * px_scale) > ndtri(1 - p.dark)
    return np.where(drop, 0, z).astype(np.float32)


def fatten(depth: np.ndarray, px: float) -> np.ndarray:
    """Active stereo's block matching: a nearer surface spreads ``px`` pixels (half that vertically)
    over a farther one beside it."""
    r = int(round(px))
    if r <= 0:
        return depth
    z = np.where(depth > 0, depth, np.inf).astype(np.float32)
    near = cv2.erode(z, np.ones((2 * max(r // 2, 0) + 1, 2 * r + 1), np.uint8))
    return np.where((near < 1e9) & (near < z - 0.01), near, depth).astype(np.float32)  # erode pads with FLT_MAX


def left_band(depth: np.ndarray, focal: float, baseline: float, px_scale: float, frame_u0: float) -> np.ndarray:
    """Pixels at frame columns u < f b / z, which the right imager does not see (RealSense's
    invalid left band); ``frame_u0``: frame column of image column 0, ``focal`` in frame pixels."""
    u = frame_u0 + np.arange(depth.shape[1], dtype=np.float32) / px_scale
    return (depth > 0) & (u[None, :] < focal * baseline / np.maximum(depth, 1e-6))


def _stereo(depth: np.ndarray, k: Intrinsics, p: Noise, rng: np.random.Generator, px_scale: float,
            frame_u0: float) -> np.ndarray:
    """RealSense D4xx: fattened edges, occlusion holes, left band, disparity noise, dropout."""
    focal = k.fx / px_scale  # the sensor's focal length in its own pixels
    z = fatten(depth.astype(np.float32), p.fatten_px * px_scale)
    valid = z > 0
    angle = ray_angle(z, k, edge_aware=True)
    drop = ~valid | projector_shadow(z[:, ::-1], focal, p.stereo_baseline, px_scale)[:, ::-1]  # second imager left
    if p.left_band:
        drop |= left_band(z, focal, p.stereo_baseline, px_scale, frame_u0)
    fb = focal * p.stereo_baseline
    sigma = z * z * np.float32(p.subpixel / fb) + _axial_angle(z, angle)  # disparity noise, to first order
    z = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
    drop |= _dropout(z, angle, p, rng, px_scale)
    return np.where(drop, 0, z).astype(np.float32)


MODELS = ("structured_light", "light_field", "tof", "active_stereo", "none")


def apply_noise(depth: np.ndarray, k: Intrinsics, p: Noise, rng: np.random.Generator, px_scale: float = 1.0,
                model: str | None = None, range_m: tuple[float, float] | None = None,
                frame_u0: float = 0.0) -> np.ndarray:
    """A noisy copy of ``depth`` (H, W) float metres, 0 = no return, by ``model`` (default
    ``p.model``) within ``range_m`` (default ``p.range``)."""
    model = model or p.model
    if model not in MODELS:
        raise ValueError(f"noise.model is {model!r}, expected one of {', '.join(MODELS)}")
    if model == "none":
        return depth.astype(np.float32)
    if model == "tof":
        z = _tof(depth, k, p, rng, px_scale)
    elif model == "active_stereo":
        z = _stereo(depth, k, p, rng, px_scale, frame_u0)
    else:
        z = _structured(depth, k, p, rng, px_scale, model)
    lo, hi = range_m or p.range
    return np.where((z < lo) | (z > hi), 0, z).astype(np.float32)


def water_dropout(depth: np.ndarray, k: Intrinsics, water, arena_from_cam: np.ndarray, px_scale: float = 1.0) -> np.ndarray:
    """Pixels seen through a tank's water surface (``synth.arenas.Water``) where the sensor gets no
    return: a wave-like pattern covering ``water.dropout`` of the surface and a glare spot straight
    below the camera. ``arena_from_cam`` (4, 4); the pattern lives on the surface, so a crop and its
    full frame lose the same spots. Returns a mask (H, W)."""
    h, w = depth.shape
    rot, origin = arena_from_cam[:3, :3], arena_from_cam[:3, 3]
    cam_from_arena = np.linalg.inv(arena_from_cam)
    corners = np.c_[water.polygon, np.full(len(water.polygon), water.level)] @ cam_from_arena[:3, :3].T + cam_from_arena[:3, 3]
    if np.any(corners[:, 2] <= 1e-3):
        return np.zeros((h, w), bool)  # the surface reaches behind the camera: leave it
    uv = np.stack([k.fx * corners[:, 0] / corners[:, 2] + k.cx, k.fy * corners[:, 1] / corners[:, 2] + k.cy], 1)
    mask = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(mask, np.round(uv * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    vs, us = np.nonzero(mask)
    x, y = ((us - k.cx) / k.fx).astype(np.float32), ((vs - k.cy) / k.fy).astype(np.float32)
    dirs = [np.float32(r[0]) * x + np.float32(r[1]) * y + np.float32(r[2]) for r in rot]  # arena directions per unit z
    s = np.float32(water.level - origin[2]) / dirs[2]  # camera z at which each ray meets the surface
    d = depth[vs, us]
    keep = (s > 0) & ((d == 0) | (d > s))
    vs, us, s = vs[keep], us[keep], s[keep]
    hx, hy = np.float32(origin[0]) + s * dirs[0][keep], np.float32(origin[1]) + s * dirs[1][keep]  # on the surface
    lost = np.zeros(len(vs), bool)
    if water.dropout > 0:  # elementwise, not matmul: BLAS threads cost more than they give here
        pattern = sum(np.cos(np.float32(kx) * hx + np.float32(ky) * hy + np.float32(ph)) for kx, ky, ph in water.waves)
        lost = pattern > np.float32(math.sqrt(len(water.waves) / 2) * ndtri(1 - water.dropout))
    if water.glare > 0:
        lost |= (hx - np.float32(origin[0])) ** 2 + (hy - np.float32(origin[1])) ** 2 < np.float32(water.glare**2)
    out = np.zeros((h, w), bool)
    out[vs[lost], us[lost]] = True
    return out
