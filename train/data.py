"""Network-ready tensors from a synth split, and label-consistent augmentation on batches."""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load_file, save_file

import skeletons
from synth.camera import Intrinsics
from synth.shards import Split
from train.config import Augment, TrainConfig
from train.preprocess import normalize_joints, object_crop, refine_center


def floor_of(cfg: TrainConfig) -> tuple[float, float] | None:
    return None if cfg.floor_band is None else (cfg.floor_band[0], cfg.floor_band[1])


@dataclass
class Prepared:
    """images (N, 1, R, R) in [-1, 1]; joints (N, T, 3) in cube units; centers (N, 3) mm; cube mm."""

    images: torch.Tensor
    joints: torch.Tensor
    centers: torch.Tensor
    cube_mm: float

    def __len__(self) -> int:
        return self.images.shape[0]

    def subset(self, idx: torch.Tensor) -> Prepared:
        return Prepared(self.images[idx], self.joints[idx], self.centers[idx], self.cube_mm)

    def every(self, r: int) -> Prepared:
        """The crops at 1/r the side (r odd), each block's centre pixel: the crops at that size
        themselves, as crops are nearest-neighbour samples at pixel centres (seq's fine crop -> para's)."""
        return self if r == 1 else Prepared(self.images[..., r // 2 :: r, r // 2 :: r], self.joints, self.centers, self.cube_mm)


PREPARE_VERSION = 2  # bump when the crop path changes: cached tensors of older versions are ignored
CACHE = "cache"


def prepare(folder: Path, skel: skeletons.Skeleton, cfg: TrainConfig, limit: int | None = None,
            cache: bool = True) -> Prepared:
    """Refine each sample's centre by centre of mass (from its stored centroid, as inference
    starts from its detection), crop the cube and normalise; keypoints to cube units.

    The result is cached in ``<split>/cache/`` under a key of the shards' checksums and the crop
    settings, so the five methods of a table prepare each split once (RANSAC costs ~3 ms a frame)."""
    split = Split(folder, skeleton_sha256=skel.sha256())
    n = len(split) if limit is None else min(limit, len(split))
    path = Path(folder) / CACHE / f"prepared-{_cache_key(split, cfg, n)}.safetensors"
    if cache and path.is_file():
        t = load_file(str(path))
        return Prepared(t["images"], t["joints"], t["centers"], float(split.manifest["settings"]["cube_mm"]))
    out = _prepare(split, cfg, n)
    if cache:
        _save_cache(path, out)
    return out


def _cache_key(split: Split, cfg: TrainConfig, n: int) -> str:
    shards = [e.get("sha256") for e in split.manifest["shards"]]
    key = {"v": PREPARE_VERSION, "shards": shards, "n": n, "px": cfg.model_px, "gate": cfg.gate_mm, "floor": floor_of(cfg)}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _save_cache(path: Path, data: Prepared) -> None:
    """Write atomically; a read-only data folder only loses the cache."""
    try:
        path.parent.mkdir(exist_ok=True)
        tmp = path.with_name(path.name + f".tmp{os.getpid()}")
        save_file({"images": data.images.contiguous(), "joints": data.joints.contiguous(),
                   "centers": data.centers.contiguous()}, str(tmp))
        os.replace(tmp, path)
    except OSError:
        pass


def _prepare(split: Split, cfg: TrainConfig, n: int) -> Prepared:
    cube = float(split.manifest["settings"]["cube_mm"])
    data = split.batch(np.arange(n), keys=("depth", "keypoints", "center", "intrinsics"))
    px = cfg.model_px
    images = np.empty((n, 1, px, px), np.float32)
    centers = np.empty((n, 3))
    for i in range(n):
        k = Intrinsics.from_array(data["intrinsics"][i])
        c = refine_center(data["depth"][i], k, data["center"][i].astype(np.float64), cube, cfg.gate_mm, floor_of(cfg))
        centers[i] = data["center"][i] if c is None else c
        images[i, 0] = object_crop(data["depth"][i], k, centers[i], cube, px, floor_of(cfg))
    joints = normalize_joints(data["keypoints"].astype(np.float64), centers, cube)
    return Prepared(torch.from_numpy(images), torch.from_numpy(joints).float(), torch.from_numpy(centers).float(), cube)


def augment(images: torch.Tensor, joints: torch.Tensor, aug: Augment, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """In-plane rotation about the crop centre, scale and shift, applied to images and keypoints
    alike (keypoint x, y follow the image; scale also scales depth offsets and z)."""
    b = images.shape[0]
    if aug.rotate == 0 and aug.scale == 0 and aug.shift == 0:
        return images, joints
    u = torch.rand(b, 4, generator=gen) * 2 - 1
    theta = u[:, 0] * math.radians(aug.rotate)
    s = 1 + u[:, 1] * aug.scale
    t = u[:, 2:] * aug.shift * 2  # cube fraction -> normalised units (cube / 2)
    cos, sin = torch.cos(theta), torch.sin(theta)
    rot = torch.stack([torch.stack([cos, -sin], -1), torch.stack([sin, cos], -1)], -2)  # (B, 2, 2)
    # keypoints: p' = s R p + t (x, y), z' = s z; image: sample output pixel q at R^-1 (q - t) / s
    xy = s[:, None, None] * (joints[..., :2] @ rot.transpose(1, 2)) + t[:, None, :]
    out_joints = torch.cat([xy, s[:, None, None] * joints[..., 2:]], -1)
    inv = rot.transpose(1, 2) / s[:, None, None]
    grid = F.affine_grid(torch.cat([inv, (-inv @ t[..., None])], -1), list(images.shape), align_corners=False)
    warped = F.grid_sample(images, grid, mode="nearest", padding_mode="border", align_corners=False)
    warped = torch.where(warped < 1, (warped * s[:, None, None, None]).clamp(-1, 1), warped)
    return warped, out_joints
