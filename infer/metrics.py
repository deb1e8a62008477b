"""Evaluation figures as numbers: runs and a split in, errors and speeds out (no files, no plots)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from infer.estimator import PoseEstimator
from infer.fullframe_eval import background_modes, evaluate_full_frames
from infer.timing import calls_per_second
from train.data import Prepared


@dataclass
class CropResult:
    """One method on the test split's crops: predictions (N, T, 3) mm and per-keypoint errors (N, T) mm."""

    method: str
    pred: np.ndarray
    dist: np.ndarray


def table_keypoints(skel) -> tuple[str, list[int]]:
    """The keypoint set a report's main table uses: NYU-14 for the hand (the paper's Table 7), else all."""
    if "nyu14" in skel.subsets:
        return "nyu14", list(skel.subsets["nyu14"])
    return "all", list(range(skel.num_keypoints))


def predict(est: PoseEstimator, data: Prepared, batch: int = 256) -> np.ndarray:
    """Keypoints (N, T, 3) mm of every prepared crop."""
    n = len(data)
    return np.concatenate([est.predict_crops(data.images[i : i + batch], data.centers[i : i + batch]) for i in range(0, n, batch)])


def summary(dist: np.ndarray, keypoints: list[int]) -> dict[str, Any]:
    """Mean, median and worst frame of the mean error over ``keypoints`` of errors (N, T) mm."""
    per_frame = dist[:, keypoints].mean(1)
    return {"mean_mm": float(per_frame.mean()), "median_mm": float(np.median(per_frame)), "worst_mm": float(per_frame.max()),
            "max_mm_per_frame": dist[:, keypoints].max(1).tolist()}


def is_chain(parents: list[int]) -> bool:
    """Each keypoint's parent is the one before it (the mouse, the fish): the chain reads both ways."""
    return list(parents) == list(range(-1, len(parents) - 1))


def swapped(pred: np.ndarray, gt: np.ndarray, parents: list[int]) -> np.ndarray | None:
    """Per frame (N,): does the prediction (N, T, 3) fit the truth better read backwards, keypoint t
    as T-1-t: head and tail swapped? None unless the skeleton is a chain (:func:`is_chain`)."""
    if not is_chain(parents):
        return None
    err = np.linalg.norm(pred - gt, axis=-1).mean(1)
    return np.linalg.norm(pred[:, ::-1] - gt, axis=-1).mean(1) < err


def swap_figures(pred: np.ndarray, gt: np.ndarray, err: np.ndarray, parents: list[int]) -> dict[str, float] | None:
    """The fraction of frames with head and tail swapped (:func:`swapped`) and their share of the
    sum of per-frame errors ``err`` (N,); None unless a chain."""
    flip = swapped(pred, gt, parents)
    if flip is None:
        return None
    return {"frames": float(flip.mean()), "error_share": float(err[flip].sum() / max(float(err.sum()), 1e-12))}


def network_fps(est: PoseEstimator, data: Prepared, batch: int, repeats: int = 20) -> float:
    """Frames/s of the network alone on prepared crops at a batch size (median of timed repeats)."""
    reps = max(1, batch // max(len(data), 1) + 1)
    images = data.images[:batch].repeat(reps, 1, 1, 1)[:batch]
    centers = data.centers[:batch].repeat(reps, 1)[:batch]
    return batch * calls_per_second(lambda: est.predict_crops(images, centers), repeats)


def full_frames(est: PoseEstimator, folder: Path, keypoints: list[int], limit: int = 200) -> dict[str, Any]:
    """Through detection on the full frames of a test_full split (:func:`infer.fullframe_eval.evaluate_full_frames`,
    no background): the found rate beside the mean over found frames, false positives on empty frames,
    the whole pipeline's frames/s at batch 1; where the split stores each frame's empty view, the same
    figures with it as background too ("with_background")."""
    if not (Path(folder) / "manifest.json").is_file():
        return {}
    res = evaluate_full_frames(est, folder, modes=background_modes(folder), limit=limit, keypoints=keypoints)
    out = {k: v for k, v in res["none"].items() if k != "per_frame"}
    if "sample" in res:
        out["with_background"] = {k: v for k, v in res["sample"].items() if k != "per_frame"}
    return out


def seq_stages(run: Path) -> dict[str, Any]:
    """A seq run's ``stages_reset`` (the stages validation reset to the identity) and ``stages`` (how many it has,
    one per keypoint and sweep: its validation curve's length), each None for a run that is not seq."""
    path = Path(run) / "metrics.json"
    metrics = json.loads(path.read_text()) if path.is_file() else {}
    curve = metrics.get("val_mean_mm_after_stage")
    return {"stages_reset": metrics.get("stages_reset"), "stages": None if curve is None else len(curve)}


def evaluate_crops(est: PoseEstimator, data: Prepared, gt: np.ndarray, method: str) -> CropResult:
    """Predictions and errors of one method on prepared crops with ground truth (N, T, 3) mm."""
    torch.set_num_threads(2)
    pred = predict(est, data)
    return CropResult(method, pred, np.linalg.norm(pred - gt, axis=-1))
