"""The foreground of a static camera's recording: what is nearer than the scene without the object.

A background is made once from frames spread over the recording (:func:`build_background`): per
pixel a quantile of depth and the sensor's noise there. :class:`Foreground` turns frames into masks
on a strided grid, nearer than the background by a noise-aware threshold with speckle removed, and
masks into blobs sized for the object at their own depth.
"""

from __future__ import annotations

import cv2
import numpy as np

from infer.detect import depth_quantiles
from infer.readers import Recording
from synth.camera import Intrinsics


def build_background(rec: Recording, n: int = 32, quantile: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """(depth, noise) (H, W) float32 mm of ``n`` frames spread over the recording: the per-pixel
    ``quantile`` (:func:`infer.detect.build_background`), the scene without the moving object
    provided it moves, and the per-pixel sensor noise (interquartile range / 1.349, a robust sigma).
    Above the median, as a mouse may sit still for most of a short clip: the synthetic sequences'
    1 s clips put the mouse's body into the median background, and the tracker lost it."""
    idx = np.unique(np.linspace(0, len(rec) - 1, min(n, len(rec))).round().astype(int))
    stack = np.stack([rec.read(i, i + 1)[0] for i in idx])
    return background_and_noise(stack, quantile)


def background_and_noise(stack: np.ndarray, quantile: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """(depth, noise) of frames (N, H, W), as :func:`build_background`."""
    bg, q25, q75 = depth_quantiles(stack, (quantile, 0.25, 0.75))
    return bg, ((q75 - q25) / 1.349).astype(np.float32)


def auto_stride(k: Intrinsics, cube: float, background: np.ndarray | None) -> int:
    """The foreground grid's stride: the cube at the background's median depth spans >= 24 strided pixels
    (a mouse 1 m below a Kinect v2 is 3 pixels wide at stride 4), at most 4."""
    z = float(np.median(background[background > 0])) if background is not None and (background > 0).any() else 1000.0
    return int(np.clip(k.fx * cube / z // 24, 1, 4))


def back_project(k: Intrinsics, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Pixels (u, v) at depth z mm -> camera-frame points (..., 3) mm."""
    return np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], -1)


class Foreground:
    """Masks and blobs of frames against one background (H, W) mm and its noise (H, W) mm or None."""

    def __init__(self, k: Intrinsics, cube: float, background: np.ndarray, noise: np.ndarray | None, stride: int = 0,
                 fg_mm: float = 10.0, noise_k: float = 3.0, fg_max_mm: float = 25.0, min_area: float = 0.02,
                 min_density: float = 0.35):
        self.k, self.cube, self.min_area, self.min_density = k, cube, min_area, min_density
        self.stride = stride or auto_stride(k, cube, background)
        self.bg_ds = background[:: self.stride, :: self.stride]
        # nearer than the background by fg_mm, or by noise_k sigma where the sensor is noisier (Kinect v2
        # floors 1 m away), at most by fg_max_mm (a still mouse widens its own pixels' spread)
        thr = np.float32(fg_mm) if noise is None else np.clip(noise_k * noise, fg_mm, fg_max_mm)
        self.fg_ds = thr if noise is None else thr[:: self.stride, :: self.stride]
        typical = float(np.nanmedian(noise[background > 0])) if noise is not None and (background > 0).any() else 2.0
        self.still_tol = max(3 * typical, 4.0)  # mm: a depth change beyond the image's typical noise

    def masks(self, frames: np.ndarray) -> np.ndarray:
        """(n, h, w) bool on the strided grid: depth nearer than the background by ``fg_mm``, speckle removed."""
        s = self.stride
        d = frames[:, ::s, ::s].astype(np.float32)
        fg = (d > 0) & ((self.bg_ds == 0) | (self.bg_ds - d > self.fg_ds))  # bg 0: never any depth there
        # a pixel is foreground where most of its 3x3 neighbourhood is: sensor speckle is single pixels
        return np.stack([cv2.medianBlur(m.view(np.uint8), 3) for m in fg]).astype(bool)

    def blobs(self, depth: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, list[tuple[int, np.ndarray, float]]]:
        """Labels (h, w) of ``mask``'s blobs, parts less than two strided pixels apart joined (a mouse's
        head and back, split where the body is within ``fg_mm`` of the floor, are one), and, of those with
        enough foreground for the object at their own depth (``min_area`` of the cube's image area
        there), (label, centroid (u, v) ds px, depth mm). Sensor noise (ToF speckle, flying pixels)
        makes many blobs of a few pixels: none passes; joined, they are sparse (``min_density`` of
        the joined blob's pixels are foreground), and a sparse blob is not kept either."""
        s, k = self.stride, self.k
        n, grown, stats, _ = cv2.connectedComponentsWithStats(cv2.dilate(mask.view(np.uint8), np.ones((3, 3), np.uint8)),
                                                               connectivity=8)
        labels = np.where(mask, grown, 0)
        area = np.bincount(labels.ravel(), minlength=n)
        far = float(depth[::s, ::s].max()) or 1.0  # the smallest a blob may be is at the farthest (strided) depth: a cheap first cut
        cand = (area[1:] >= 2) & (area[1:] >= self.min_density * stats[1:, cv2.CC_STAT_AREA])
        cand &= area[1:] >= self.min_area * (k.fx * self.cube / far / s) ** 2
        keep = []
        for j in np.flatnonzero(cand) + 1:
            x, y, w, h = stats[j, :4]
            v, u = np.nonzero(labels[y : y + h, x : x + w] == j)
            v, u = v + y, u + x
            z = depth[v * s, u * s]
            z = float(np.median(z[z > 0])) if (z > 0).any() else 0.0
            if z > 0 and area[j] >= self.min_area * (k.fx * self.cube / z / s) ** 2:
                keep.append((int(j), np.array([u.mean(), v.mean()]), z))
        return labels, keep

    def clean(self, labels: np.ndarray, keep: list[tuple[int, np.ndarray, float]]) -> np.ndarray:
        """The foreground of the kept blobs only (h, w) bool."""
        return np.isin(labels, [j for j, _, _ in keep]) if keep else np.zeros(labels.shape, bool)
