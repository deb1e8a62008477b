"""The evaluation report of one object: every trained method on the test split.

Reads the runs, computes the figures (:mod:`infer.metrics`), draws them (:mod:`infer.figures`) and
writes reports/<object>/: report.md (:mod:`infer.report`), results.json, errors.npz (each method's
per-frame mean error over the table's keypoint set, for paired comparisons), cumulative error curves,
per-keypoint errors, an overlay gallery, the worst frames and seq's keypoint-by-keypoint refinement.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from infer import figures, metrics
from infer.estimator import PoseEstimator
from infer.report import markdown
from synth.shards import Split
from train.data import Prepared, prepare
from train.methods import NAMES
from train.models import Seq
from train.run import find_runs

ERRORS = "errors.npz"  # per method: (test frames,) mean keypoint error (mm) over the table's set


def _prepared(est: PoseEstimator, test_dir: Path, n: int, cache: dict[tuple, Prepared]) -> Prepared:
    key = (est.cfg.model_px, est.cfg.gate_mm, est.cfg.floor_band)
    if key not in cache:
        cache[key] = prepare(test_dir, est.skel, est.cfg, limit=n)
    return cache[key]


def _method_result(est: PoseEstimator, crop: metrics.CropResult, data: Prepared, sets: dict[str, list[int]],
                   full_dir: Path, full_limit: int, table_set: list[int], gt: np.ndarray) -> dict[str, Any]:
    return {"sets": {name: metrics.summary(crop.dist, kps) for name, kps in sets.items()},
            "swapped": metrics.swap_figures(crop.pred, gt, crop.dist[:, table_set].mean(1), list(est.skel.parents)),
            "per_keypoint_mm": crop.dist.mean(0).tolist(), "run": str(est.run),
            "fps_batch1": metrics.network_fps(est, data, 1), "fps_batch64": metrics.network_fps(est, data, 64),
            "runs_on": est.net.runs_on,  # after its timing: a network whose export failed ran in torch
            "full_frames": metrics.full_frames(est, full_dir, table_set, full_limit), **metrics.seq_stages(est.run)}


def _pictures(folder: Path, split: Split, crops: dict[str, metrics.CropResult], ests: dict[str, PoseEstimator],
              prepared: dict[tuple, Prepared], table_set: list[int], obj: str) -> float:
    skel = next(iter(ests.values())).skel
    parents, n = list(skel.parents), len(split) if not crops else len(next(iter(crops.values())).pred)
    worst = {m: c.dist[:, table_set].max(1) for m, c in crops.items()}
    mean = {m: c.dist[:, table_set].mean(1) for m, c in crops.items()}
    x_max = figures.curves(worst, folder / "cdf_max.png", f"{obj}: largest keypoint error per frame")
    figures.curves(mean, folder / "cdf_mean.png", f"{obj}: mean keypoint error per frame")
    figures.per_keypoint_plot({m: c.dist.mean(0) for m, c in crops.items()}, list(skel.keypoints), folder / "per_keypoint.png")
    settings = split.manifest["settings"]
    span = settings["cube_mm"] * settings["crop_margin"]
    shown = [m for m in ("baseline", "para", "seq") if m in crops] or list(crops)
    pick = np.linspace(0, n - 1, min(16, n)).astype(int)
    tiles = [figures.overlay(split[int(i)], {m: crops[m].pred[i] for m in shown}, parents, span) for i in pick]
    cv2.imwrite(str(folder / "gallery.png"), figures.grid(tiles, 8))
    tiles = [figures.label(figures.overlay(split[int(i)], {m: crops[m].pred[i]}, parents, span), f"{m} {mean[m][i]:.0f} mm")
             for m in crops for i in np.argsort(-mean[m])[:4]]
    cv2.imwrite(str(folder / "worst.png"), figures.grid(tiles, 8))
    if "seq" in ests and isinstance(ests["seq"].model, Seq):
        est = ests["seq"]
        d = _prepared(est, Path(split.folder), n, prepared)
        i = int(np.argmax(mean["para"] - mean["seq"])) if "para" in mean else 0
        img = figures.seq_refinement(est.model, d.images[i : i + 1], d.centers[i : i + 1], est.cube_mm, split[i], parents, span)
        cv2.imwrite(str(folder / "seq_refinement.png"), img)
    return x_max


def evaluate(obj: str, runs: Path = Path("runs"), data: Path = Path("data"), out: Path = Path("reports"),
             preset: str = "fast", limit: int | None = None, full_limit: int = 200) -> dict[str, Any]:
    """Evaluate every trained method of ``obj``; write the report folder; return results.json's content."""
    torch.set_num_threads(2)
    found = find_runs(runs, obj, preset, NAMES)
    if not found:
        raise FileNotFoundError(f"{Path(runs) / obj}: no trained runs for preset {preset!r}; run make train OBJECT={obj} first")
    folder = Path(out) / obj
    folder.mkdir(parents=True, exist_ok=True)
    test_dir = Path(data) / obj / "test"
    split = Split(test_dir)
    n = len(split) if limit is None else min(limit, len(split))
    ests = {m: PoseEstimator.load(p) for m, p in found.items()}
    skel = next(iter(ests.values())).skel
    set_name, table_set = metrics.table_keypoints(skel)
    sets = {set_name: table_set, **({"all": list(range(skel.num_keypoints))} if set_name != "all" else {})}
    gt = split.batch(np.arange(n), keys=("keypoints",))["keypoints"].astype(np.float64)
    prepared: dict[tuple, Prepared] = {}
    results: dict[str, Any] = {"object": obj, "preset": preset, "test_frames": n, "device": platform.processor() or "cpu",
                               "torch_threads": torch.get_num_threads(), "table_set": set_name, "num_keypoints": skel.num_keypoints,
                               "sets": {k: [skel.keypoints[i] for i in v] for k, v in sets.items()}, "methods": {}}
    crops = {}
    for m, est in ests.items():
        d = _prepared(est, test_dir, n, prepared)
        crops[m] = metrics.evaluate_crops(est, d, gt, m)
        results["methods"][m] = _method_result(est, crops[m], d, sets, Path(data) / obj / "test_full", full_limit, table_set, gt)
    results["curve_range_mm"] = _pictures(folder, split, crops, ests, prepared, table_set, obj)
    titles = {"nyu14": "NYU-14 keypoints (the paper's Table 7 set)", "all": f"all {skel.num_keypoints} keypoints"}
    (folder / "report.md").write_text(markdown(results, {k: titles[k] for k in sets}, "seq" in ests))
    (folder / "results.json").write_text(json.dumps(results, indent=1))
    np.savez_compressed(folder / ERRORS, **{m: c.dist[:, table_set].mean(1).astype(np.float32) for m, c in crops.items()})
    return results
