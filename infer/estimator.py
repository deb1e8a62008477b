"""PoseEstimator: a full depth frame in mm -> keypoints (T, 3) in mm in the camera frame.

Detection (depth gating or floor removal, largest blob, centre of mass), then the same cube crop
and normalisation as training (:mod:`train.preprocess`), then the trained network.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from synth.camera import Intrinsics
from train.data import floor_of
from train.preprocess import denormalize_joints, fit_plane, object_crop, refine_center
from train.run import load_model

MAX_GRAPHS = 8  # traced input shapes kept per estimator; other shapes run eagerly
# Full frames: after the first estimate, crop again around its keypoint centroid (training crops are
# centred on the true one) and estimate again. The detected centre of a hand is pulled towards the
# forearm (median 40 mm off): test_full mean, para, 100 frames, 0 -> 1 pass: hand 49.4 -> 21.8 mm,
# fish 3.28 -> 3.24, mouse 10.69 -> 10.89.
RECENTRE = 1
DEPTH_RANGE_MM = (150.0, 4000.0)


@dataclass(frozen=True)
class Estimate:
    """keypoints (T, 3) mm in the camera frame, or None with ``reason`` when no object was found."""

    keypoints: np.ndarray | None
    center: np.ndarray | None = None
    reason: str = ""

    @property
    def found(self) -> bool:
        return self.keypoints is not None


def as_intrinsics(intrinsics: Intrinsics | dict | Sequence[float] | None, shape: tuple[int, int]) -> Intrinsics:
    """Intrinsics from an Intrinsics, a mapping with fx, fy, cx, cy, or (fx, fy, cx, cy); checked."""
    h, w = shape
    if intrinsics is None:
        raise ValueError("intrinsics: missing; pass fx, fy, cx, cy of the depth camera")
    if isinstance(intrinsics, Intrinsics):
        k = intrinsics
    elif isinstance(intrinsics, dict):
        missing = [key for key in ("fx", "fy", "cx", "cy") if key not in intrinsics]
        if missing:
            raise ValueError(f"intrinsics: missing {missing}; expected fx, fy, cx, cy")
        k = Intrinsics(float(intrinsics["fx"]), float(intrinsics["fy"]), float(intrinsics["cx"]), float(intrinsics["cy"]), w, h)
    else:
        vals = list(intrinsics)
        if len(vals) != 4:
            raise ValueError(f"intrinsics: expected (fx, fy, cx, cy), got {len(vals)} numbers")
        k = Intrinsics(*(float(v) for v in vals), w, h)
    if (k.width, k.height) != (w, h):
        raise ValueError(f"intrinsics: made for {k.width}x{k.height}, the frame is {w}x{h}")
    k.check("intrinsics")
    return k


def check_depth(depth: np.ndarray) -> np.ndarray:
    """A (H, W) depth frame in mm as float32; clear errors for anything else."""
    if not isinstance(depth, np.ndarray):
        raise ValueError(f"depth: expected a numpy array (H, W) in mm, got {type(depth).__name__}")
    if depth.ndim != 2 or min(depth.shape) < 8:
        raise ValueError(f"depth: expected shape (H, W) of at least 8 x 8, got {depth.shape}")
    if depth.dtype not in (np.uint16, np.float32, np.float64, np.int32, np.uint32):
        raise ValueError(f"depth: expected uint16 or float millimetres, got dtype {depth.dtype}")
    d = depth.astype(np.float32)
    bad = ~np.isfinite(d)
    if bad.any():
        raise ValueError(f"depth: {int(bad.sum())} pixels are NaN or inf; mark missing depth with 0")
    if (d < 0).any():
        raise ValueError("depth: negative values; expected millimetres >= 0 (0 = missing)")
    return d


def _largest_blob(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of ``mask``."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def _facing(pts: np.ndarray, normal: np.ndarray, where: np.ndarray, max_deg: float = 60.0) -> np.ndarray:
    """The pixels of ``where`` whose surface is within ``max_deg`` of parallel to the plane of
    ``normal`` (an animal's back, not a wall's face); tangents as np.gradient's, at those pixels only
    (np.gradient and np.cross over a whole 1024^2 frame took 90 of its 160 ms)."""
    h, w = where.shape
    v, u = np.nonzero(where)
    u0, u1, v0, v1 = np.maximum(u - 1, 0), np.minimum(u + 1, w - 1), np.maximum(v - 1, 0), np.minimum(v + 1, h - 1)
    a = (pts[v, u1] - pts[v, u0]) / (u1 - u0)[:, None]
    b = (pts[v1, u] - pts[v0, u]) / (v1 - v0)[:, None]
    n = np.cross(a, b)
    cos = np.abs(n @ normal) / np.maximum(np.linalg.norm(n, axis=-1), 1e-9)
    out = np.zeros_like(where)
    out[v, u] = cos > np.cos(np.radians(max_deg))
    return out


def detect(depth_mm: np.ndarray, k: Intrinsics, cube_mm: float, gate_mm: float, floor: tuple[float, float] | None,
           depth_range: tuple[float, float] = DEPTH_RANGE_MM) -> np.ndarray | None:
    """Object centre (3,) mm in a full frame, or None: the largest blob of the nearest depth layer
    (``gate_mm`` deep), or of the points ``floor`` mm above the dominant plane whose surface
    faces up (not a wall's face); then centre of mass."""
    valid = (depth_mm > depth_range[0]) & (depth_mm < depth_range[1])
    if valid.sum() < 20:
        return None
    v, u = np.mgrid[0 : depth_mm.shape[0], 0 : depth_mm.shape[1]]
    z = depth_mm
    pts = np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], -1)
    if floor is None:
        near = np.percentile(z[valid], 1)
        mask = valid & (z <= near + (gate_mm if gate_mm > 0 else cube_mm / 2))
    else:
        flat = pts[valid]
        n, d = fit_plane(flat[:: max(1, len(flat) // 3000)], np.random.default_rng(0), iters=64)
        height = pts @ n - d
        mask = _facing(pts, n, valid & (height > floor[0]) & (height < floor[1]))
    mask = _largest_blob(mask)
    if mask.sum() < 10:
        return None
    return refine_center(depth_mm, k, pts[mask].mean(0), cube_mm, gate_mm, floor)


class PoseEstimator:
    """Load a run (para, seq with its para, or any other method) and estimate poses."""

    def __init__(self, run: Path, cfg, skel, model: torch.nn.Module, cube_mm: float, recentre: int = RECENTRE):
        self.run, self.cfg, self.skel, self.model, self.cube_mm = run, cfg, skel, model.eval(), cube_mm
        self.floor, self.recentre = floor_of(cfg), recentre
        self.graphs: dict[tuple[int, ...], torch.jit.ScriptModule] = {}

    @classmethod
    def load(cls, run_dir: str | Path, recentre: int = RECENTRE) -> PoseEstimator:
        """``recentre``: passes that re-centre the cube on the estimate (see :meth:`estimate_batch`)."""
        cfg, skel, model, cube = load_model(Path(run_dir))
        return cls(Path(run_dir), cfg, skel, model, cube, recentre)

    @torch.no_grad()
    def predict_crops(self, images: torch.Tensor, centers: torch.Tensor) -> np.ndarray:
        """Normalised crops (B, 1, R, R) and their centres (B, 3) mm -> keypoints (B, T, 3) mm."""
        out = self.graph(images, centers)(images, centers)
        return denormalize_joints(out.double(), centers.double(), self.cube_mm).numpy()

    def predict_batch(self, crops: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """(network input, centre mm) pairs -> keypoints (B, T, 3) mm."""
        images = torch.from_numpy(np.stack([c[0] for c in crops]))[:, None]
        return self.predict_crops(images, torch.from_numpy(np.stack([c[1] for c in crops])).float())

    def graph(self, images: torch.Tensor, centers: torch.Tensor) -> torch.nn.Module:
        """The model traced and frozen for this input shape (seq's 21-23 small stages run ~2.5x
        faster at batch 1 without Python between ops); the same ops, so the same output."""
        key = tuple(images.shape)
        if key not in self.graphs:
            if len(self.graphs) >= MAX_GRAPHS:
                return self.model
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                self.graphs[key] = torch.jit.freeze(torch.jit.trace(self.model, (images, centers), check_trace=False))
        return self.graphs[key]

    def prepare(self, depth: np.ndarray, intrinsics) -> tuple[np.ndarray, np.ndarray] | Estimate:
        """(network input (R, R), centre) of a frame, or an Estimate saying why there is none."""
        d = check_depth(depth)
        k = as_intrinsics(intrinsics, d.shape)
        if not (d > 0).any():
            return Estimate(None, reason="all-zero frame: no depth at all")
        center = detect(d, k, self.cube_mm, self.cfg.gate_mm, self.floor)
        if center is None:
            return Estimate(None, reason=f"no object within {DEPTH_RANGE_MM[0]:.0f}-{DEPTH_RANGE_MM[1]:.0f} mm")
        return object_crop(d, k, center, self.cube_mm, self.cfg.input_px, self.floor), center

    def crop_around(self, depth: np.ndarray, intrinsics, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(network input, centre) of the cube around an estimate's keypoint centroid, refined as
        training's crops are around the true centroid."""
        d = check_depth(depth)
        k = as_intrinsics(intrinsics, d.shape)
        guess = keypoints.mean(0).astype(np.float64)
        refined = refine_center(d, k, guess, self.cube_mm, self.cfg.gate_mm, self.floor)
        c = guess if refined is None else refined
        return object_crop(d, k, c, self.cube_mm, self.cfg.input_px, self.floor), c

    def estimate(self, depth: np.ndarray, intrinsics) -> Estimate:
        """One full frame (H, W) in mm (uint16 or float) -> Estimate."""
        return self.estimate_batch([depth], [intrinsics])[0]

    def estimate_batch(self, depths: Sequence[np.ndarray], intrinsics: Sequence) -> list[Estimate]:
        """Many frames at once: detection per frame, one network pass for all found objects, then
        ``recentre`` passes, each cropping again around the last estimate's keypoint centroid."""
        if len(depths) != len(intrinsics):
            raise ValueError(f"estimate_batch: {len(depths)} frames but {len(intrinsics)} intrinsics")
        prepared = [self.prepare(d, k) for d, k in zip(depths, intrinsics, strict=True)]
        found = [i for i, p in enumerate(prepared) if not isinstance(p, Estimate)]
        out: list[Estimate] = [p if isinstance(p, Estimate) else Estimate(None) for p in prepared]
        if not found:
            return out
        crops = [prepared[i] for i in found]
        kps = self.predict_batch(crops)
        for _ in range(self.recentre):
            crops = [self.crop_around(depths[i], intrinsics[i], kp) for i, kp in zip(found, kps, strict=True)]
            kps = self.predict_batch(crops)
        for j, i in enumerate(found):
            out[i] = Estimate(kps[j].astype(np.float32), crops[j][1])
        return out
