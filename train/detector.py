"""A learned centre detector (CenterNet-style) on a downsampled full depth frame.

  python -m train.detector --object mouse --data DIR --runs DIR [--steps N] [key=value ...]

The frame is resampled to a grid whose focal length is fixed per object (``grid_focal``: the crop
cube spans about ``cube_cells`` cells at the training data's typical depth, whatever the camera's
resolution or focal length), its depth taken relative to the frame's median valid depth in cube
units (plus a valid-depth channel), and a small fully convolutional network outputs a centre
heatmap (the keypoint centroid's projection; all zero without an object) and a sub-cell offset.
The heatmap's peak is the presence score; the threshold that says "absent" is chosen on a
validation split and saved with the run. Reads ``DIR/<object>/detect_train`` and ``detect_val``
(full-frame splits: ``python -m synth ... full_frame=true frames.absent=0.2``); writes
``runs/<object>/detector-fast/`` (weights.safetensors, config.json, metrics.json).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

import skeletons
from skeletons.config import (
    STRICT,
    Bool,
    Float,
    Fraction,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    load,
    merge,
    parse_overrides,
)
from synth.camera import Intrinsics, project
from synth.shards import Split
from train.config import detection_defaults
from train.loop import batch_indices, optimizer
from train.members import combined, fit_each
from train.run import CONFIG, METRICS, RunError, load_network_run, save_json, save_weights

NAME = "detector-fast"  # the run folder's name under runs/<object>/
OUT_STRIDE = 2  # grid cells per heatmap cell
DEPTH_RANGE_MM = (150.0, 4000.0)  # as infer.detect: nearer or farther is no depth


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of a detector run (saved as its config.json; the run rebuilds itself from it)."""

    __pydantic_config__ = STRICT

    object: str = "mouse"
    cube_mm: PositiveFloat = 150.0  # the pose run's crop cube (the skeleton's sidecar)
    view: Literal["top", "front"] = "top"
    cube_cells: PositiveFloat = 14.0  # cells the cube spans at z_ref_mm
    z_ref_mm: PositiveFloat = 750.0  # the training frames' median object depth (set by train())
    depth_clip: PositiveFloat = 8.0  # normalised depth is clipped to +-this (cube units)
    width: PositiveInt = 16  # channels of the stride-2 stage (half at stride 1, twice at stride 4)
    sigma: PositiveFloat = 0.08  # heatmap Gaussian's sigma as a fraction of the cube's size on the grid
    patch: PositiveInt = 64  # training crops of the grid, cells, a multiple of 4 (inference: the whole grid)
    steps: NonNegativeInt = 2000
    batch: PositiveInt = 16
    lr: PositiveFloat = 2e-3
    weight_decay: NonNegativeFloat = 0.0
    seed: NonNegativeInt = 0
    threshold: Fraction = 0.5  # presence below this: absent (chosen on the validation split)
    # the second input channel (grid_input). "closing" was measured on the mouse (its detection.yaml settings, 6000 steps,
    # behind the kept verifier, seq, no background): its own detect_val 570 -> 611 of 706 found at its threshold, 6 -> 10
    # of 194 empty frames over it; through the whole pipeline detect_val 639 -> 643 right, 0 -> 1 wrong (cost 67 -> 67),
    # test_full 313 -> 316 of 359 (mean over found 6.63 -> 6.00 mm), the held-out mazes 106 -> 109 of 365, where its
    # strongest peak lay within 40 px of the mouse in 5 -> 6 frames. With shift=[-4,4] as well: 576, 10; 636, 1 (cost 74);
    # 317 (6.90 mm); the mazes 114, 11 frames. Not the mazes' answer, and a verifier retrained on its proposals moves the
    # figures as much (infer.centre_detector): "farthest" stays
    local: Literal["farthest", "closing"] = "farthest"
    shift: tuple[Float, Float] = (-0.1, 0.1)  # training: the first channel shifted by this much (cube units)
    # a fourth output, the centre's depth, in place of the depth map's under the peak (infer.centre_detector): the fish's
    # strongest peaks lay over 0.3 cubes off in depth in 36% of test_full frames with it read from the map (the tank's
    # bottom beside a thin body), 6% with the head; the hand's 12% -> 34% (its nearest surface is the hand), the mouse's
    # 5% -> 9%. Off by default.
    depth_head: Bool = False
    # copies trained alike from seeds seed, seed + 1, ..., their outputs averaged: two trainings of one mouse detector on the
    # same frames found 71 and 76 of test_full's 86 frames with the object (the same verifier), the pair of them 79
    members: PositiveInt = 1
    # the first this many frames of each training split (0: all): the verifier learns from more frames of the same split
    # than the detector needs (train/detection.yaml's mouse)
    frames: NonNegativeInt = 0

    def __post_init__(self) -> None:
        if self.members < 1:
            raise ValueError(f"detector setting members={self.members}: expected at least 1")

    @property
    def outputs(self) -> int:
        """Output channels: heatmap logit, offset x, y and (``depth_head``) the centre's depth."""
        return 4 if self.depth_head else 3

    @property
    def window(self) -> int:
        """The local-depth channel's window (cells, odd): about the cube at ``z_ref_mm``."""
        return int(self.cube_cells) // 2 * 2 + 1

    @property
    def grid_focal(self) -> float:
        """The grid's focal length (px): the cube spans ``cube_cells`` cells at ``z_ref_mm``."""
        return self.cube_cells * self.z_ref_mm / self.cube_mm


def config_for(obj: str, overrides: Sequence[str] = ()) -> DetectorConfig:
    """Defaults from the skeleton's sidecar (cube, view) <- the object's section of ``detection.yaml``
    (:func:`train.config.detection_defaults`) <- ``key=value`` overrides, checked by the strict
    loader (:mod:`skeletons.config`: unknown keys and mistyped values are one-line errors)."""
    from synth.settings import settings_for

    s = settings_for(skeletons.load(obj))
    raw = merge({"object": obj, "cube_mm": float(s.cube_mm), "view": s.camera.view}, detection_defaults(obj, "detector"))
    return load(DetectorConfig, merge(raw, parse_overrides(list(overrides))), f"{obj} detector settings")


# --- the grid -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class GridMap:
    """A frame of ``width`` x ``height`` px sampled at ``w`` x ``h`` cells: cell (i, j) is frame
    pixel (rows[i], cols[j]) = floor((i + 0.5) sy), floor((j + 0.5) sx); a frame point (u, v)
    (pixel centres at integers) is at grid (x, y) = ((u + 0.5) / sx - 0.5, (v + 0.5) / sy - 0.5)."""

    sx: float
    sy: float
    w: int
    h: int
    rows: np.ndarray
    cols: np.ndarray

    @classmethod
    def of(cls, k: Intrinsics, grid_focal: float) -> GridMap:
        w, h = max(4, round(k.width * grid_focal / k.fx)), max(4, round(k.height * grid_focal / k.fy))
        sx, sy = k.width / w, k.height / h
        cols = np.minimum(((np.arange(w) + 0.5) * sx).astype(np.int64), k.width - 1)
        rows = np.minimum(((np.arange(h) + 0.5) * sy).astype(np.int64), k.height - 1)
        return cls(sx, sy, w, h, rows, cols)

    def to_grid(self, uv: np.ndarray) -> np.ndarray:
        """Frame pixels (..., 2) -> grid coordinates (..., 2)."""
        return (np.asarray(uv, np.float64) + 0.5) / np.array([self.sx, self.sy]) - 0.5

    def to_frame(self, xy: np.ndarray) -> np.ndarray:
        """Grid coordinates (..., 2) -> frame pixels (..., 2)."""
        return (np.asarray(xy, np.float64) + 0.5) * np.array([self.sx, self.sy]) - 0.5


def grid_input(depth_mm: np.ndarray, gm: GridMap, cube_mm: float, clip: float, window: int,
               local: str = "farthest", median: float | None = None) -> np.ndarray:
    """The network input (3, h, w) float32 of a frame (H, W) mm, in cube units, 0 where invalid:
    depth minus the frame's median valid depth, clipped to +-``clip``; how far a pixel stands out
    of what lies around it, clipped to [-``clip``, 0]: ``local`` "farthest": depth minus the
    farthest valid depth within ``window`` cells (a grey dilation), "closing": minus the grey
    closing of the depth by a disk of ``window`` // 3 cells (the surface a body narrower than the
    disk stands on: a maze arm, not the lab floor beside it); the valid mask. ``median``: the
    frame's :func:`frame_median` where the caller has it already (the depth head's reference)."""
    d = depth_mm[gm.rows[:, None], gm.cols[None, :]].astype(np.float32)
    valid = (d > DEPTH_RANGE_MM[0]) & (d < DEPTH_RANGE_MM[1])
    d = np.where(valid, d, 0).astype(np.float32)
    med = grid_median(d, valid) if median is None else median
    rel = np.where(valid, np.clip((d - med) / cube_mm, -clip, clip), 0)
    if local == "closing":
        r = max(1, window // 6)
        far = cv2.morphologyEx(d, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    elif local == "farthest":
        far = cv2.dilate(d, cv2.getStructuringElement(cv2.MORPH_RECT, (window, window)))
    else:
        raise ValueError(f"local={local!r}: expected 'farthest' or 'closing'")
    out = np.where(valid & (far > 0), np.clip((d - far) / cube_mm, -clip, 0), 0)
    return np.stack([rel, out, valid]).astype(np.float32)


def grid_median(d: np.ndarray, valid: np.ndarray) -> float:
    """The grid's median valid depth (mm): :func:`grid_input`'s reference, and the depth head's."""
    return float(np.median(d[valid])) if valid.any() else 0.0


def frame_median(depth_mm: np.ndarray, gm: GridMap) -> float:
    """:func:`grid_median` of a frame on its grid."""
    d = depth_mm[gm.rows[:, None], gm.cols[None, :]].astype(np.float32)
    return grid_median(d, (d > DEPTH_RANGE_MM[0]) & (d < DEPTH_RANGE_MM[1]))


def centre_target(xy: np.ndarray | None, h: int, w: int, sigma: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None]:
    """(heatmap (h, w) with 1 at the cell nearest grid point ``xy`` (2,) and a Gaussian of ``sigma``
    cells around it; the offset (2,) from that cell to ``xy``; the cell (row, col)); all zero and
    None without an object. A centre outside the grid (partly out of view) is clamped into it."""
    if xy is None:
        return np.zeros((h, w), np.float32), np.zeros(2, np.float32), None
    x, y = float(np.clip(xy[0], 0, w - 1)), float(np.clip(xy[1], 0, h - 1))
    j, i = int(round(x)), int(round(y))
    yy, xx = np.mgrid[0:h, 0:w]
    heat = np.exp(-((xx - j) ** 2 + (yy - i) ** 2) / (2 * sigma**2)).astype(np.float32)
    return heat, np.array([x - j, y - i], np.float32), (i, j)


def sample_centre(sample: dict[str, np.ndarray], k: Intrinsics, gm: GridMap) -> tuple[np.ndarray | None, float]:
    """The keypoint centroid's grid point (2,) and depth (mm) of a sample, or (None, 0) when absent."""
    if "present" in sample and not sample["present"]:
        return None, 0.0
    c = np.asarray(sample["keypoints"], np.float64).mean(0)
    return gm.to_grid(project(k, c)), float(c[2])


# --- the network --------------------------------------------------------------------------------

def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, dilation, dilation, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CentreNet(nn.Module):
    """(B, 3, H, W) grid input (H, W multiples of 4) -> (B, outputs, H/2, W/2) at :data:`OUT_STRIDE`:
    heatmap logit, offset x, y (output cells) and, with 4 outputs, the centre's depth (:func:`depth_at`).
    Stride 1, 2 and 4 stages (the last dilated: a receptive field of several cubes, so walls and the
    floor around a blob count), the stride-4 features upsampled onto the stride-2 ones."""

    def __init__(self, width: int = 16, outputs: int = 3):
        super().__init__()
        c1, c2, c3 = max(4, width // 2), width, 2 * width
        self.s1 = _conv(3, c1)
        self.s2 = nn.Sequential(_conv(c1, c2, 2), _conv(c2, c2))
        self.s3 = nn.Sequential(_conv(c2, c3, 2), _conv(c3, c3), _conv(c3, c3, dilation=2), _conv(c3, c3, dilation=4))
        self.up, self.mix = nn.Conv2d(c3, c2, 1), _conv(c2, c2)
        self.head = nn.Conv2d(c2, outputs, 1)
        with torch.no_grad():
            self.head.bias.copy_(torch.tensor([-2.19] + [0.0] * (outputs - 1)))  # CenterNet's prior of 0.1

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b = self.s2(self.s1(x))
        c = self.s3(b)
        return self.head(self.mix(b + self.up(F.interpolate(c, scale_factor=2.0, mode="nearest"))))


def build(cfg: DetectorConfig) -> nn.Module:
    """The network of a run: one :class:`CentreNet`, or :class:`train.members.Members` of ``cfg.members``."""
    return combined([CentreNet(cfg.width, cfg.outputs) for _ in range(cfg.members)])


def pad4(x: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) zero-padded at the bottom and right to multiples of 4 (zero: no depth)."""
    h, w = x.shape[-2:]
    return F.pad(x, (0, -w % 4, 0, -h % 4))


def heat_loss(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """CenterNet's focal loss (alpha 2, beta 4) of logits and targets (B, H, W), per object
    (a batch without objects: per batch)."""
    p = torch.sigmoid(logit).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    pos_loss = -(torch.log(p) * (1 - p) ** 2 * pos).sum()
    neg_loss = -(torch.log(1 - p) * p**2 * (1 - target) ** 4 * (1 - pos)).sum()
    return (pos_loss + neg_loss) / pos.sum().clamp(min=1)


def detector_loss(out: torch.Tensor, heat: torch.Tensor, off: torch.Tensor, mask: torch.Tensor, dz: torch.Tensor,
                  depth_head: bool) -> torch.Tensor:
    """The training loss of a batch (:func:`training_batch`'s targets): :func:`heat_loss`, plus the L1 of
    the sub-cell offset and (``depth_head``) of the depth at the centre's cell."""
    n = mask.sum().clamp(min=1)
    loss = heat_loss(out[:, 0], heat) + ((out[:, 1:3] - off[:, :, None, None]).abs().sum(1) * mask).sum() / n
    if depth_head:
        loss = loss + ((out[:, 3] - dz[:, None, None]).abs() * mask).sum() / n
    return loss


# --- data ---------------------------------------------------------------------------------------

@dataclass
class Grids:
    """A split as grids: inputs (3, h, w) per frame, the centre's grid point (2,) or None, its
    depth (mm), and the frame's map and intrinsics."""

    inputs: list[np.ndarray]
    centres: list[np.ndarray | None]
    depths: list[float]
    maps: list[GridMap]
    ks: list[Intrinsics]
    medians: list[float]  # each frame's grid median (mm): the depth head's reference


def load_grids(folder: Path, cfg: DetectorConfig, limit: int | None = None) -> Grids:
    """Every full frame of a split (``full``, ``keypoints``, ``present``, ``frame_intrinsics``) as grids."""
    split = Split(folder)
    if "full" not in split.keys:
        raise ValueError(f"{folder}: no full frames; render it with full_frame=true")
    g = Grids([], [], [], [], [], [])
    n = min(limit or len(split), len(split))
    for i in range(n):
        s = split[i]
        k = Intrinsics.from_array(s["frame_intrinsics"])
        gm = GridMap.of(k, cfg.grid_focal)
        xy, z = sample_centre(s, k, gm)
        med = frame_median(s["full"], gm)
        g.inputs.append(grid_input(s["full"], gm, cfg.cube_mm, cfg.depth_clip, cfg.window, cfg.local, med))
        g.centres.append(xy)
        g.depths.append(z)
        g.maps.append(gm)
        g.ks.append(k)
        g.medians.append(med)
    return g


def load_splits(root: Path, names: str, cfg: DetectorConfig, limit: int | None = None) -> Grids:
    """:func:`load_grids` of the comma-separated split ``names`` under ``root`` (the first ``limit`` frames of each),
    concatenated."""
    g = Grids([], [], [], [], [], [])
    for name in names.split(","):
        part = load_grids(root / name, cfg, limit)
        for f in dataclasses.fields(Grids):
            getattr(g, f.name).extend(getattr(part, f.name))
    return g


def sigma_cells(cfg: DetectorConfig, z_mm: float) -> float:
    """The heatmap Gaussian's sigma (cells) for an object at depth ``z_mm``."""
    return max(0.7, cfg.sigma * cfg.grid_focal * cfg.cube_mm / max(z_mm, 1.0))


def training_batch(g: Grids, idx: np.ndarray, cfg: DetectorConfig, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
    """(inputs (B, 3, P, P), heatmaps (B, P, P), offsets (B, 2), peak mask (B, P, P)) of random
    ``patch``-cell crops (zero-padded; containing the centre 4 times in 5) with random flips and
    (top view) transposes; the first channel shifted by ``cfg.shift`` (the median moves between
    frames; an arena raised above the lab floor lies far nearer than the median).
    Targets are at the output's resolution (``patch / OUT_STRIDE`` cells)."""
    p, q = cfg.patch, cfg.patch // OUT_STRIDE
    xs, hs, offs, masks, dzs = [], [], [], [], []
    for i in idx:
        x, c = g.inputs[i], g.centres[i]
        h, w = x.shape[1:]
        cx, cy = (np.clip(c, 0, [w - 1, h - 1]) if c is not None else (None, None))
        lo_x = rng.integers(min(0, w - p), max(0, w - p) + 1)
        lo_y = rng.integers(min(0, h - p), max(0, h - p) + 1)
        if c is not None and rng.random() < 0.8:  # keep the centre inside, at least 4 cells from the edge
            lo_x = int(np.clip(lo_x, np.ceil(cx) + 4 - p, np.floor(cx) - 4))
            lo_y = int(np.clip(lo_y, np.ceil(cy) + 4 - p, np.floor(cy) - 4))
        img = np.zeros((x.shape[0], p, p), np.float32)
        sx0, sy0 = max(lo_x, 0), max(lo_y, 0)
        sx1, sy1 = min(lo_x + p, w), min(lo_y + p, h)
        img[:, sy0 - lo_y : sy1 - lo_y, sx0 - lo_x : sx1 - lo_x] = x[:, sy0:sy1, sx0:sx1]
        shift = np.float32(rng.uniform(*cfg.shift))
        img[0] += shift * img[-1]
        dzs.append(depth_target(g.depths[i], g.medians[i], cfg) + shift if c is not None else 0.0)  # the shift moves the median
        local = None
        if c is not None:
            local = np.array([cx - lo_x, cy - lo_y])
            if not (0 <= local[0] <= p - 1 and 0 <= local[1] <= p - 1):
                local = None  # the crop cut the centre off: nothing to find in it
        local = None if local is None else (local + 0.5) / OUT_STRIDE - 0.5
        heat, off, cell = centre_target(local, q, q, sigma_cells(cfg, g.depths[i]) / OUT_STRIDE)
        mask = np.zeros((q, q), np.float32)
        if cell is not None:
            mask[cell] = 1
        img, heat, off, mask = _flip(img, heat, off, mask, rng, cfg.view == "top")
        xs.append(img), hs.append(heat), offs.append(off), masks.append(mask)
    return (torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(hs)), torch.from_numpy(np.stack(offs)),
            torch.from_numpy(np.stack(masks)), torch.tensor(dzs, dtype=torch.float32))


def depth_target(z_mm: float, median_mm: float, cfg: DetectorConfig) -> float:
    """The depth head's target: the centre's depth relative to the grid's median, in cube units (as the first input channel)."""
    return float(np.clip((z_mm - median_mm) / cfg.cube_mm, -cfg.depth_clip, cfg.depth_clip))


def depth_at(out: torch.Tensor, i: int, j: int, median_mm: float | None, cfg: DetectorConfig) -> float | None:
    """The centre's depth (mm) that a depth head predicts at output cell (i, j), given the frame's
    median (:func:`frame_median`); None without a depth head."""
    if median_mm is None or out.shape[0] < 4:
        return None
    return median_mm + cfg.cube_mm * float(out[3, i, j].clamp(-cfg.depth_clip, cfg.depth_clip))


def _flip(img, heat, off, mask, rng: np.random.Generator, transpose: bool):
    """Random horizontal and vertical flips (and a transpose when ``transpose``) of one example;
    the offset flips with the image (a flipped cell j is p - 1 - j)."""
    if rng.random() < 0.5:
        img, heat, mask, off = img[:, :, ::-1], heat[:, ::-1], mask[:, ::-1], off * [-1, 1]
    if rng.random() < 0.5:
        img, heat, mask, off = img[:, ::-1], heat[::-1], mask[::-1], off * [1, -1]
    if transpose and rng.random() < 0.5:
        img, heat, mask, off = img.transpose(0, 2, 1), heat.T, mask.T, off[::-1]
    return (np.ascontiguousarray(img), np.ascontiguousarray(heat), np.asarray(off, np.float32).copy(),
            np.ascontiguousarray(mask))


# --- decoding and the threshold -----------------------------------------------------------------

def peak_cell(out: torch.Tensor, h: int, w: int) -> tuple[torch.Tensor, int, int]:
    """(the heatmap (H', W') in [0, 1] without the padding, the row and column of its peak) of one
    network output for a grid of ``h`` x ``w`` cells."""
    heat = torch.sigmoid(out[0, : -(-h // OUT_STRIDE), : -(-w // OUT_STRIDE)])
    i, j = divmod(int(torch.argmax(heat)), heat.shape[1])
    return heat, i, j


def decode(out: torch.Tensor, h: int, w: int) -> tuple[float, np.ndarray]:
    """(presence score: the heatmap's peak in [0, 1], the peak's grid point (2,) with its sub-cell
    offset) of one network output (3, H', W') for a grid of ``h`` x ``w`` cells (the rest is padding)."""
    heat, i, j = peak_cell(out, h, w)
    dx, dy = (float(v) for v in out[1:3, i, j].clamp(-0.5, 0.5))
    return float(heat[i, j]), (np.array([j + dx, i + dy]) + 0.5) * OUT_STRIDE - 0.5


@torch.no_grad()
def predict(model: nn.Module, x: np.ndarray) -> tuple[float, np.ndarray]:
    """decode() of the model on one grid input (3, h, w)."""
    h, w = x.shape[1:]
    return decode(model(pad4(torch.from_numpy(x)[None]))[0], h, w)


def choose_threshold(present: np.ndarray, absent: np.ndarray, fp_weight: float = 5.0) -> float:
    """The presence threshold with fewest misses + ``fp_weight`` x false positives over scores of
    frames with (``present``) and without (``absent``) the object, midway in its gap."""
    s = np.unique(np.concatenate([present, absent, [0.0, 1.0]]))
    cands = (s[:-1] + s[1:]) / 2
    cost = [(present < t).sum() + fp_weight * (absent >= t).sum() for t in cands]
    return float(cands[int(np.argmin(cost))])


def validate(model: nn.Module, g: Grids, cfg: DetectorConfig) -> dict:
    """Scores and centre errors (px, mm at the true depth) on a split; found = score >= threshold."""
    model.eval()
    scores, err_px = [], []
    for x, c, gm in zip(g.inputs, g.centres, g.maps, strict=True):
        score, xy = predict(model, x)
        scores.append(score)
        err_px.append(np.nan if c is None else float(np.linalg.norm(gm.to_frame(xy) - gm.to_frame(c))))
    scores, err_px = np.array(scores), np.array(err_px)
    present = np.array([c is not None for c in g.centres])
    return {"scores": scores, "err_px": err_px, "present": present}


def summary(v: dict, threshold: float, depths: list[float], ks: list[Intrinsics]) -> dict:
    """Found rate, false positives and the centre error over found frames (px; mm across the ray)."""
    pres, found = v["present"], v["scores"] >= threshold
    hit = pres & found
    mm = np.array([e * d / k.fx for e, d, k in zip(v["err_px"], depths, ks, strict=True)])
    return {"frames_with_object": int(pres.sum()), "found": int(hit.sum()), "found_rate": float(hit.sum() / max(pres.sum(), 1)),
            "frames_without_object": int((~pres).sum()), "false_positives": int((found & ~pres).sum()),
            "centre_px_mean_found": float(np.mean(v["err_px"][hit])) if hit.any() else None,
            "centre_px_median_found": float(np.median(v["err_px"][hit])) if hit.any() else None,
            "centre_mm_lateral_mean_found": float(np.mean(mm[hit])) if hit.any() else None,
            "threshold": threshold}


# --- training and the run folder ----------------------------------------------------------------

def train(cfg: DetectorConfig, data: Path, runs: Path, train_split: str = "detect_train", val_split: str = "detect_val",
          progress: bool = True) -> Path:
    """Train on ``data/<object>/<train_split>``, choose the threshold on ``val_split`` (each may name
    several splits, comma-separated), write the run."""
    root = Path(data) / cfg.object
    probe, limit = Split(root / train_split.split(",")[0]), cfg.frames or None
    if "present" in probe.keys:
        b = probe.batch(np.arange(min(limit or len(probe), len(probe))), keys=("keypoints", "present"))
        kp = b["keypoints"][b["present"].astype(bool)]
        if len(kp):
            cfg = dataclasses.replace(cfg, z_ref_mm=float(np.median(kp.mean(1)[:, 2])))
    g, val = load_splits(root, train_split, cfg, limit), load_splits(root, val_split, cfg)
    t0 = time.perf_counter()
    seeds = [dataclasses.replace(cfg, seed=cfg.seed + m) for m in range(cfg.members)]
    fitted = fit_each(functools.partial(fit, g=g, progress=progress), seeds)
    model = combined([net for net, _ in fitted])
    losses = [float(np.mean(lo[-100:])) for _, lo in fitted]
    v = validate(model, val, cfg)
    thr = choose_threshold(v["scores"][v["present"]], v["scores"][~v["present"]])
    cfg = dataclasses.replace(cfg, threshold=thr)
    folder = Path(runs) / cfg.object / NAME
    folder.mkdir(parents=True, exist_ok=True)
    save_weights(model, folder)
    save_json(folder / CONFIG, dataclasses.asdict(cfg))
    save_json(folder / METRICS, {"val": summary(v, thr, val.depths, val.ks), "train_seconds": time.perf_counter() - t0,
                                 "final_loss": float(np.mean(losses)), "final_loss_members": losses, "train_frames": len(g.inputs),
                                 "val_frames": len(val.inputs)})
    return folder


def fit(cfg: DetectorConfig, g: Grids, progress: bool = True,
        rng: np.random.Generator | None = None) -> tuple[CentreNet, list[float]]:
    """One network trained on ``g`` from ``cfg.seed`` (``rng``: the batches' crops and flips, else
    from the seed too), and its loss per step."""
    torch.manual_seed(cfg.seed)
    model = CentreNet(cfg.width, cfg.outputs)
    opt, sched = optimizer(model.parameters(), cfg, cfg.steps)
    rng = np.random.default_rng(cfg.seed) if rng is None else rng
    t0, losses = time.perf_counter(), []
    for step in range(cfg.steps):
        model.train()
        x, heat, off, mask, dz = training_batch(g, batch_indices(len(g.inputs), cfg.batch, step, cfg.seed), cfg, rng)
        loss = detector_loss(model(x), heat, off, mask, dz, cfg.depth_head)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
        if progress and (step % 200 == 0 or step == cfg.steps - 1):
            print(f"seed {cfg.seed} step {step}/{cfg.steps} loss {np.mean(losses[-200:]):.4f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return model, losses


def load_detector(folder: str | Path) -> tuple[DetectorConfig, nn.Module]:
    """(config, network in eval mode) of a detector run folder."""
    return load_network_run(folder, DetectorConfig, build, "cube_cells", "detector", "train.detector")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.detector", description="Train the learned centre detector.")
    ap.add_argument("--object", required=True, help="mouse, fish or hand")
    ap.add_argument("--data", type=Path, required=True, help="folder holding <object>/detect_train and detect_val")
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--train-split", default="detect_train", help="split(s) under DIR/<object>/, comma-separated")
    ap.add_argument("--val-split", default="detect_val", help="split(s) choosing the presence threshold")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: 2 spin against a busy core)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("overrides", nargs="*", help="detector settings, e.g. width=24 patch=64")
    args = ap.parse_intermixed_args(argv)
    torch.set_num_threads(max(1, args.threads))
    try:
        cfg = config_for(args.object, [*args.overrides, *([f"steps={args.steps}"] if args.steps else [])])
        folder = train(cfg, args.data, args.runs, args.train_split, args.val_split, not args.quiet)
    except (ValueError, RunError, skeletons.URDFError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    m = json.loads((folder / METRICS).read_text())["val"]
    print(f"{folder}: val found {m['found']}/{m['frames_with_object']}, false positives {m['false_positives']}/"
          f"{m['frames_without_object']}, threshold {m['threshold']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
