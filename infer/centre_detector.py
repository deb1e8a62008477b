"""The learned centre detector (:mod:`train.detector`) on full frames: heatmap peak -> frame pixel
-> the depth there -> a 3D centre, as an :class:`infer.detect.Detection` that the estimator refines
and crops exactly as it does the geometric detector's (:meth:`infer.estimator.PoseEstimator.crop_at`).

The presence score is the heatmap's peak; below the run's threshold (chosen on its validation split)
the frame is "absent". With a background (per-pixel median of the recording), the heatmap is kept
only where the frame is nearer than the background by more than the sensor's noise (dilated by a
quarter cube): whatever does not move cannot be the peak.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from infer.detect import DEPTH_RANGE_MM, Detection, Target, floor_margin
from infer.runtime import Compiled, onnx_cache
from synth.camera import Intrinsics
from train.detector import (
    OUT_STRIDE,
    DetectorConfig,
    GridMap,
    decode,
    depth_at,
    frame_median,
    grid_input,
    load_detector,
    pad4,
    peak_cell,
)

WINDOW_CELLS = 0.5  # the depth at a peak: over frame pixels within this many grid cells of it
NEAR_QUANTILE = 25  # ... this percentile of their depths (the body, not the floor beside it)
PEAK_CELLS = 2  # heatmap peaks (proposals) are local maxima over this many output cells around them
# a peak's second centre (each_peak's ``second``, detectors without a depth head): the near surface of a wider window
# under it, for a peak whose first centre lies on what is behind the object (the hand's test_full misses: peaks within
# 35 px of the hand, centres 90-160 mm too far). Through the whole pipeline (seq, detect_val, no background; cost =
# misses + 5 x (empty frames reported + wrong objects)): the hand 449 -> 460 right, wrong 2 -> 4, reported 1 -> 1, cost
# 53 -> 50 (with the estimator's SECOND_MARGIN: 459, 3, 1, cost 47); the mouse 637 -> 639, 0, 0, cost 69 -> 67 (either
# way); the fish (a depth head) 453 -> 456, wrong 2 -> 4, cost 31 -> 36, so not with a depth head. Windows tried on the
# misses alone (cells, percentile; vouched right / wrong): the hand's 40 (1, 25) 4/1, (2, 10) 8/2, (4, 10) 11/3, (4, 5)
# 11/4; the mouse's 69 (4, 10) 4/0; the fish's 23 (1, 25) 7/0, (4, 10) 3/1
# Tried and not kept: from above, a second centre at the window's far surface (its 90th percentile, raised by half the
# body's thickness) for a mouse under a cage's lid or a food hopper: in 6 of the mouse's test_full misses the strongest
# peak lay within 45 mm of the mouse but its centre 66-164 mm too near (on the lid), the verifier's at the true centre
# 0.99-1.00. Taken for the near one: with the kept verifier detect_val found 640 right, 2 wrong (cost 67 -> 74; on
# test_full's misses 7 right, 3 wrong, the wrong scored 0.9996-1.0000, the right 0.9969-0.9998); with a verifier mined
# with these second centres too (the same settings and seed) 641, 0 wrong (cost 65), test_full 313 -> 316 of 359, but
# the held-out mazes 106 -> 73 (that verifier with no second centres at all: 73 too). The hand's verifier mined with its
# own second centres: detect_val 459 -> 445 right (cost 47 -> 61). A verifier's training moves these figures more than
# the rule does
SECOND_WINDOW_CELLS = 4
SECOND_QUANTILE = 10


def centre_from_peak(depth_mm: np.ndarray, k: Intrinsics, uv: np.ndarray, radius_px: float,
                     inward_mm: float, quantile: float = NEAR_QUANTILE) -> np.ndarray | None:
    """The 3D centre (3,) mm under frame pixel ``uv`` (2,): back-projected at the ``quantile``
    of the valid depths within ``radius_px`` of it, moved ``inward_mm`` along the ray (keypoints
    lie that far beneath the surface the camera sees); None without depth there."""
    u, v = (int(round(float(c))) for c in uv)
    r = max(1, int(np.ceil(radius_px)))
    h, w = depth_mm.shape
    win = depth_mm[max(v - r, 0) : min(v + r + 1, h), max(u - r, 0) : min(u + r + 1, w)]
    z = win[(win > DEPTH_RANGE_MM[0]) & (win < DEPTH_RANGE_MM[1])]
    if len(z) == 0:
        return None
    d = float(np.percentile(z, quantile))
    ray = np.array([(float(uv[0]) - k.cx) / k.fx, (float(uv[1]) - k.cy) / k.fy, 1.0])
    return ray * d + inward_mm * ray / np.linalg.norm(ray)


def local_peaks(logits: np.ndarray, r: int, min_score: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(the heatmap (H', W') in [0, 1] of ``logits``, the (rows, cols) of its local maxima within ``r``
    cells (ties included) that reach ``min_score``), in row-major order."""
    heat = (1.0 / (1.0 + np.exp(-np.clip(logits, -80.0, 80.0)))).astype(np.float32)
    biggest = cv2.dilate(heat, np.ones((2 * r + 1, 2 * r + 1), np.uint8))  # the border does not count, as -inf padding
    return heat, np.nonzero((heat == biggest) & (heat >= min_score))


@dataclass
class CentreDetector:
    """A trained detector run and the target it looks for (inward depth from its reach)."""

    cfg: DetectorConfig
    model: nn.Module
    target: Target
    run: Path | None = None
    backend: str = "onnxruntime"  # what runs the network (:mod:`infer.runtime`)
    _bg: tuple[weakref.ref, Intrinsics, np.ndarray] | None = field(default=None, repr=False)

    @cached_property
    def net(self) -> Compiled:
        """The network as :mod:`infer.runtime` runs it, built at first use."""
        return Compiled(self.model, self.backend, f"detector {self.run}", onnx_cache(self.run))

    @classmethod
    def load(cls, run: str | Path, target: Target, backend: str = "onnxruntime") -> CentreDetector:
        cfg, model = load_detector(run)
        if abs(cfg.cube_mm - target.cube_mm) > 1e-6:
            raise ValueError(f"detector {run}: trained for a {cfg.cube_mm:g} mm cube, the pose run uses {target.cube_mm:g} mm")
        return cls(cfg, model, target, Path(run), backend)

    @torch.no_grad()
    def heatmap(self, depth_mm: np.ndarray, k: Intrinsics) -> tuple[torch.Tensor, GridMap, float | None]:
        """The network output (3 or 4, H', W') on a frame (H, W) mm, the frame's grid map, and with a
        depth head the frame's median depth (its reference; None without one)."""
        gm = GridMap.of(k, self.cfg.grid_focal)
        med = frame_median(depth_mm, gm) if self.cfg.depth_head else None
        cfg = self.cfg
        x = pad4(torch.from_numpy(grid_input(depth_mm, gm, cfg.cube_mm, cfg.depth_clip, cfg.window, cfg.local, med))[None])
        return self.net(x)[0], gm, med

    def moving(self, depth_mm: np.ndarray, background: np.ndarray, k: Intrinsics, gm: GridMap, shape: tuple[int, int]) -> torch.Tensor:
        """Output cells (H', W') where the frame is nearer than ``background`` by more than the noise,
        dilated by a quarter cube; the background's grid is sampled once per array."""
        if background.shape != depth_mm.shape:
            raise ValueError(f"background: shape {background.shape}, expected the frame's {depth_mm.shape}")
        cached = self._bg
        if cached is None or cached[0]() is not background or cached[1] != k:
            b = background[gm.rows[:, None], gm.cols[None, :]].astype(np.float32)
            self._bg = cached = (weakref.ref(background), k, b)
        b = cached[2]
        d = depth_mm[gm.rows[:, None], gm.cols[None, :]].astype(np.float32)
        ok = (d > DEPTH_RANGE_MM[0]) & (b > DEPTH_RANGE_MM[0]) & (b - d > floor_margin(b))
        r = max(1, round(self.cfg.cube_cells / 4))
        ok = cv2.dilate(ok.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        out = np.zeros(shape, np.float32)
        small = ok[::OUT_STRIDE, ::OUT_STRIDE]
        out[: small.shape[0], : small.shape[1]] = small
        return torch.from_numpy(out)

    def scored(self, depth_mm: np.ndarray, k: Intrinsics,
               background: np.ndarray | None = None) -> tuple[torch.Tensor, GridMap, float | None] | str:
        """:meth:`heatmap`'s output with the heatmap's logits pushed to -30 where nothing moved (with a
        ``background``), the grid map and the median; or why there is nothing to look at."""
        out, gm, med = self.heatmap(depth_mm, k)
        if background is None:
            return out, gm, med
        fg = self.moving(depth_mm, background, k, gm, tuple(out.shape[1:]))
        if not fg.any():
            return "nothing nearer than the background (by more than the noise)"
        return torch.cat([torch.where(fg > 0, out[:1], torch.full_like(out[:1], -30.0)), out[1:]]), gm, med

    def peaks(self, depth_mm: np.ndarray, k: Intrinsics, background: np.ndarray | None = None, top: int = 5,
              min_score: float = 0.02) -> list[tuple[float, np.ndarray]]:
        """Up to ``top`` local maxima of the heatmap (within :data:`PEAK_CELLS` output cells), the
        strongest first, as (score, 3D centre (3,) mm); scores below ``min_score`` left out."""
        return [(score, c) for score, c, _ in self.each_peak(depth_mm, k, background, top, min_score)]

    def each_peak(self, depth_mm: np.ndarray, k: Intrinsics, background: np.ndarray | None = None, top: int = 5,
                  min_score: float = 0.02, second: bool = False) -> Iterator[tuple[float, np.ndarray, bool]]:
        """:meth:`peaks` one at a time as (score, centre, whether it is a second centre), each 3D centre found only
        when asked for: a caller that stops at the first peak it accepts
        (:meth:`infer.estimator.PoseEstimator.verified`) skips the rest; ``second``: after each peak's centre, a
        second one under it at the near surface of a wider window (:data:`SECOND_WINDOW_CELLS`,
        :data:`SECOND_QUANTILE`), asked for only when the first was not taken."""
        got = self.scored(depth_mm, k, background)
        if isinstance(got, str):
            return
        out, gm, med = got
        o = out.numpy()  # numpy from here: the mouse's test_full, seq, one process: the same estimates, 0.97x the time per frame
        heat, (rows, cols) = local_peaks(o[0, : -(-gm.h // OUT_STRIDE), : -(-gm.w // OUT_STRIDE)], PEAK_CELLS, min_score)
        scores = heat[rows, cols]
        for n in np.argsort(-scores, kind="stable")[:top]:
            i, j = int(rows[n]), int(cols[n])
            dx, dy = (float(v) for v in np.clip(o[1:3, i, j], -0.5, 0.5))
            uv = gm.to_frame((np.array([j + dx, i + dy]) + 0.5) * OUT_STRIDE - 0.5)
            c = self._centre(depth_mm, k, gm, depth_at(out, i, j, med, self.cfg), uv)
            if c is not None:
                yield float(scores[n]), c, False
            if second and not self.cfg.depth_head:  # a depth head's centre is the network's own depth, not a window's
                c = centre_from_peak(depth_mm, k, uv, SECOND_WINDOW_CELLS * max(gm.sx, gm.sy), self.target.reach.depth,
                                     SECOND_QUANTILE)
                if c is not None:
                    yield float(scores[n]), c, True

    def _centre(self, depth_mm: np.ndarray, k: Intrinsics, gm: GridMap, z: float | None, uv: np.ndarray) -> np.ndarray | None:
        """The 3D centre (3,) mm of a peak at frame pixel ``uv``: at depth ``z`` mm where the network
        predicts one (:func:`train.detector.depth_at`), else under the peak (:func:`centre_from_peak`)."""
        if z is None:
            return centre_from_peak(depth_mm, k, uv, WINDOW_CELLS * max(gm.sx, gm.sy), self.target.reach.depth)
        return np.array([(float(uv[0]) - k.cx) / k.fx * z, (float(uv[1]) - k.cy) / k.fy * z, z])

    def detect(self, depth_mm: np.ndarray, k: Intrinsics, background: np.ndarray | None = None) -> Detection:
        """The object's centre in a full frame (H, W) mm, or not found with a reason."""
        got = self.scored(depth_mm, k, background)
        if isinstance(got, str):
            return Detection(None, got)
        out, gm, med = got
        score, xy = decode(out, gm.h, gm.w)
        if score < self.cfg.threshold:
            return Detection(None, f"presence {score:.2f} below the detector's threshold {self.cfg.threshold:.2f}: no object", score=score)
        uv = gm.to_frame(xy)
        _, i, j = peak_cell(out, gm.h, gm.w)  # decode's peak
        c = self._centre(depth_mm, k, gm, depth_at(out, i, j, med, self.cfg), uv)
        if c is None:
            return Detection(None, f"no depth around the heatmap's peak at pixel ({uv[0]:.0f}, {uv[1]:.0f})", score=score)
        return Detection(c, score=score)
