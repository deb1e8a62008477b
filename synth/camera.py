"""Pinhole geometry in OpenCV convention (x right, y down, z forward): projection, metric-cube
crops and the shifted intrinsics that render a crop directly. numpy and OpenCV only, shared by synth,
training crops and inference on full frames."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def as_array(self) -> np.ndarray:
        """(6,) float64: fx, fy, cx, cy, width, height."""
        return np.array([self.fx, self.fy, self.cx, self.cy, self.width, self.height], dtype=np.float64)

    @staticmethod
    def from_array(a: np.ndarray) -> Intrinsics:
        fx, fy, cx, cy, w, h = (float(v) for v in a)
        return Intrinsics(fx, fy, cx, cy, int(round(w)), int(round(h)))

    def check(self, where: str = "intrinsics") -> None:
        """Raise ValueError unless the numbers describe a plausible camera."""
        vals = self.as_array()
        if not np.all(np.isfinite(vals)) or self.fx <= 0 or self.fy <= 0 or self.width <= 0 or self.height <= 0:
            raise ValueError(f"{where}: expected positive finite fx, fy, width, height, got {vals.tolist()}")
        if not (-self.width <= self.cx <= 2 * self.width and -self.height <= self.cy <= 2 * self.height):
            raise ValueError(f"{where}: principal point ({self.cx}, {self.cy}) is far outside the "
                             f"{self.width}x{self.height} image")


def project(k: Intrinsics, points: np.ndarray) -> np.ndarray:
    """Camera-frame points (..., 3) -> pixel coordinates (..., 2) (pixel centres at integers)."""
    z = points[..., 2]
    if points.ndim == 1:  # one point: the same arithmetic without np.stack's overhead (the tracker projects ~20 a frame)
        return np.array([k.fx * points[0] / z + k.cx, k.fy * points[1] / z + k.cy])
    return np.stack([k.fx * points[..., 0] / z + k.cx, k.fy * points[..., 1] / z + k.cy], -1)


@dataclass(frozen=True)
class CropBox:
    """Square window of a frame: top-left edge (u0, v0) and side ``size``, in frame pixels
    (continuous coordinates in which pixel centres are integers, so pixel u spans u +- 0.5)."""

    u0: float
    v0: float
    size: float

    def as_array(self) -> np.ndarray:
        return np.array([self.u0, self.v0, self.size], dtype=np.float64)


def cube_box(k: Intrinsics, center: np.ndarray, cube: float) -> CropBox:
    """The square that a cube of side ``cube`` (same unit as ``center``) centred at the
    camera-frame point ``center`` spans in the image, at the centre's depth (Deep Prior's crop)."""
    u, v = project(k, center)
    size = k.fx * cube / center[2]
    return CropBox(float(u - size / 2), float(v - size / 2), float(size))


def crop_intrinsics(k: Intrinsics, box: CropBox, res: int) -> Intrinsics:
    """Intrinsics of the crop ``box`` resampled to ``res`` x ``res``: rendering with these gives the
    pixels of cropping and resizing the full frame."""
    s = res / box.size
    return Intrinsics(k.fx * s, k.fy * s, (k.cx - box.u0) * s - 0.5, (k.cy - box.v0) * s - 0.5, res, res)


def frame_box_in_crop(k_frame: Intrinsics, k_crop: Intrinsics) -> CropBox:
    """Inverse of :func:`crop_intrinsics`: the frame-pixel box that a crop's intrinsics describe."""
    s = k_crop.fx / k_frame.fx
    size = k_crop.width / s
    return CropBox(k_frame.cx - (k_crop.cx + 0.5) / s, k_frame.cy - (k_crop.cy + 0.5) / s, size)


def crop_from_frame(depth: np.ndarray, k: Intrinsics, box: CropBox, res: int) -> np.ndarray:
    """Resample the square ``box`` of a full depth frame to ``res`` x ``res`` (nearest neighbour,
    so no depth is invented across edges); outside the frame is 0."""
    s = res / box.size
    m = np.array([[s, 0, -box.u0 * s - 0.5 + 0.5 * s], [0, s, -box.v0 * s - 0.5 + 0.5 * s]], dtype=np.float64)
    return cv2.warpAffine(depth, m, (res, res), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
