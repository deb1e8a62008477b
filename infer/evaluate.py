"""The evaluation report of one object: every trained method on the test split.

Writes reports/<object>/: report.md (a table like the paper's Tables 5-7), results.json,
cumulative error curves, per-keypoint errors, an overlay gallery (ground truth black, baseline
blue, para red, seq green), the worst frames per method, seq's keypoint-by-keypoint refinement,
FPS at batch 1 and 64, and the full-frame (detection) figure beside the crop-based one.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from infer.estimator import PoseEstimator  # noqa: E402
from infer.timing import calls_per_second  # noqa: E402
from synth.camera import Intrinsics, project  # noqa: E402
from synth.preview import depth_to_colour, draw_skeleton  # noqa: E402
from synth.shards import Split  # noqa: E402
from train.config import METHODS  # noqa: E402
from train.data import Prepared, prepare  # noqa: E402
from train.models import Seq  # noqa: E402

COLOURS = {"gt": (0, 0, 0), "baseline": (255, 0, 0), "deepprior": (255, 0, 255), "para": (0, 0, 255),
           "para-dof": (0, 165, 255), "seq": (0, 160, 0)}  # BGR: black, blue, magenta, red, orange, green
PAPER_LABEL = {"baseline": "CNN-baseline", "deepprior": "Deep Prior", "para": "deep-L2S-para",
               "para-dof": "deep-L2S-para (URDF joints)", "seq": "deep-L2S-seq"}


@dataclass
class MethodResult:
    method: str
    pred: np.ndarray  # (N, T, 3) mm
    fps: dict[str, float]
    full: dict[str, Any]


def find_runs(runs: Path, obj: str, preset: str) -> dict[str, Path]:
    """Trained runs (with metrics.json) of each method for the object and preset."""
    out = {}
    for m in METHODS:
        folder = runs / obj / f"{m}-{preset}"
        if (folder / "metrics.json").is_file():
            out[m] = folder
    return out


def fps(est: PoseEstimator, data: Prepared, batch: int, repeats: int = 20) -> float:
    """Network frames/s at a batch size (median of timed repeats), 2 threads as configured."""
    images = data.images[:batch].repeat(max(1, batch // max(len(data), 1) + 1), 1, 1, 1)[:batch]
    centers = data.centers[:batch].repeat(max(1, batch // max(len(data), 1) + 1), 1)[:batch]
    return batch * calls_per_second(lambda: est.predict_crops(images, centers), repeats)


def full_frames(est: PoseEstimator, folder: Path, limit: int = 200) -> dict[str, Any]:
    """Mean error through detection on the full frames of the test_full split, beside its crops."""
    if not (folder / "manifest.json").is_file():
        return {}
    split = Split(folder)
    cam = split.manifest["settings"]["camera"]
    k = Intrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])
    n = min(limit, len(split))
    errs, missed, t0 = [], 0, time.perf_counter()
    for i in range(n):
        s = split[i]
        e = est.estimate(s["full"], k)
        if not e.found:
            missed += 1
            continue
        errs.append(float(np.linalg.norm(e.keypoints - s["keypoints"], axis=-1).mean()))
    seconds = time.perf_counter() - t0
    return {"frames": n, "missed": missed, "mean_mm": float(np.mean(errs)) if errs else None,
            "median_mm": float(np.median(errs)) if errs else None, "pipeline_fps_batch1": n / seconds}


def curves(errors: dict[str, np.ndarray], path: Path, title: str) -> None:
    d = np.linspace(0, 80, 161)
    plt.figure(figsize=(5, 4))
    for m, e in errors.items():
        plt.plot(d, [(e <= x).mean() * 100 for x in d], label=PAPER_LABEL[m], color=np.array(COLOURS[m][::-1]) / 255)
    plt.xlabel("distance threshold D (mm)")
    plt.ylabel("frames within D (%)")
    plt.title(title)
    plt.grid(alpha=0.3)
    plt.legend()
    plt.tight_layout()
    plt.savefig(path, dpi=110)
    plt.close()


def per_keypoint_plot(per_kp: dict[str, np.ndarray], names: list[str], path: Path) -> None:
    plt.figure(figsize=(max(6, 0.35 * len(names) * len(per_kp) / 2), 4))
    width = 0.8 / len(per_kp)
    for j, (m, e) in enumerate(per_kp.items()):
        plt.bar(np.arange(len(names)) + j * width, e, width, label=PAPER_LABEL[m], color=np.array(COLOURS[m][::-1]) / 255)
    plt.xticks(np.arange(len(names)) + 0.4 - width / 2, names, rotation=70, fontsize=7)
    plt.ylabel("mean error (mm)")
    plt.legend(fontsize=7)
    plt.tight_layout()
    plt.savefig(path, dpi=110)
    plt.close()


def overlay(sample: dict[str, np.ndarray], preds: dict[str, np.ndarray], parents: list[int], span: float, tile: int = 192) -> np.ndarray:
    """The stored crop in false colour with ground truth and each method's keypoints projected."""
    k = Intrinsics.from_array(sample["intrinsics"])
    img = cv2.resize(depth_to_colour(sample["depth"], float(sample["center"][2]), span), (tile, tile), interpolation=cv2.INTER_NEAREST)
    scale = tile / sample["depth"].shape[1]
    img = draw_skeleton(img, project(k, sample["keypoints"]), parents, colour=COLOURS["gt"], scale=scale)
    for m, p in preds.items():
        img = draw_skeleton(img, project(k, p), parents, colour=COLOURS[m], scale=scale)
    return img


def grid(tiles: list[np.ndarray], cols: int) -> np.ndarray:
    rows = -(-len(tiles) // cols)
    h, w = tiles[0].shape[:2]
    out = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        out[r * h : (r + 1) * h, c * w : (c + 1) * w] = t
    return out


def seq_refinement(est: PoseEstimator, data: Prepared, sample: dict[str, np.ndarray], i: int, parents: list[int],
                   span: float) -> np.ndarray:
    """One frame after para and after each seq stage: the paper's keypoint-by-keypoint figure."""
    model: Seq = est.model
    tiles = []
    with torch.no_grad():
        for upto in range(len(model.stages) + 1):
            out = model(data.images[i : i + 1], data.centers[i : i + 1], upto=upto)
            mm = (out.double() * est.cube_mm / 2 + data.centers[i : i + 1, None].double()).numpy()[0]
            tile = overlay(sample, {"seq" if upto else "para": mm}, parents, span, 160)
            cv2.putText(tile, "para" if upto == 0 else f"stage {upto}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
            tiles.append(tile)
    return grid(tiles, min(len(tiles), 8))


def table(rows: list[tuple[str, dict[str, Any]]], hand: bool) -> list[str]:
    head = "| method | mean (mm) | median (mm) | worst frame (mm) |" + (" NYU-14 mean (mm) |" if hand else "")
    head += " full frames mean (mm) | FPS b=1 | FPS b=64 |"
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for m, r in rows:
        cells = [PAPER_LABEL[m], f"{r['mean_mm']:.1f}", f"{r['median_mm']:.1f}", f"{r['worst_mm']:.1f}"]
        if hand:
            cells.append(f"{r['nyu14_mean_mm']:.1f}")
        ff = r.get("full_frames", {})
        cells.append("-" if not ff or ff.get("mean_mm") is None else f"{ff['mean_mm']:.1f} ({ff['missed']} missed)")
        cells += [f"{r['fps_batch1']:.0f}", f"{r['fps_batch64']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def evaluate(obj: str, runs: Path = Path("runs"), data: Path = Path("data"), out: Path = Path("reports"),
             preset: str = "fast", limit: int | None = None, full_limit: int = 200) -> dict[str, Any]:
    """Evaluate every trained method of ``obj``; write the report folder; return results.json's content."""
    torch.set_num_threads(2)
    found = find_runs(runs, obj, preset)
    if not found:
        raise FileNotFoundError(f"{runs / obj}: no trained runs for preset {preset!r}; run make train OBJECT={obj} first")
    folder = out / obj
    folder.mkdir(parents=True, exist_ok=True)
    test_dir = data / obj / "test"
    split = Split(test_dir)
    n = len(split) if limit is None else min(limit, len(split))
    ests = {m: PoseEstimator.load(p) for m, p in found.items()}
    skel = next(iter(ests.values())).skel
    parents = list(skel.parents)
    gt = split.batch(np.arange(n), keys=("keypoints",))["keypoints"].astype(np.float64)
    prepared: dict[tuple, Prepared] = {}
    results: dict[str, Any] = {"object": obj, "preset": preset, "test_frames": n, "device": platform.processor() or "cpu",
                               "torch_threads": torch.get_num_threads(), "methods": {}}
    preds, errors, max_errors, per_kp = {}, {}, {}, {}
    for m, est in ests.items():
        key = (est.cfg.input_px, est.cfg.gate_mm, tuple(est.cfg.floor_band))
        if key not in prepared:
            prepared[key] = prepare(test_dir, skel, est.cfg, limit=n)
        d = prepared[key]
        pred = np.concatenate([est.predict_crops(d.images[i : i + 256], d.centers[i : i + 256]) for i in range(0, n, 256)])
        dist = np.linalg.norm(pred - gt, axis=-1)  # (N, T)
        preds[m], errors[m], max_errors[m], per_kp[m] = pred, dist.mean(1), dist.max(1), dist.mean(0)
        r = {"mean_mm": float(dist.mean()), "median_mm": float(np.median(dist.mean(1))), "worst_mm": float(dist.mean(1).max()),
             "per_keypoint_mm": dist.mean(0).tolist(), "fps_batch1": fps(est, d, 1), "fps_batch64": fps(est, d, 64),
             "run": str(found[m])}
        if "nyu14" in skel.subsets:
            r["nyu14_mean_mm"] = float(dist[:, list(skel.subsets["nyu14"])].mean())
        r["full_frames"] = full_frames(est, data / obj / "test_full", full_limit)
        results["methods"][m] = r
    curves(max_errors, folder / "cdf_max.png", f"{obj}: largest keypoint error per frame")
    curves(errors, folder / "cdf_mean.png", f"{obj}: mean keypoint error per frame")
    per_keypoint_plot(per_kp, list(skel.keypoints), folder / "per_keypoint.png")
    span = split.manifest["settings"]["cube_mm"] * split.manifest["settings"]["crop_margin"]
    shown = [m for m in ("baseline", "para", "seq") if m in preds] or list(preds)
    pick = np.linspace(0, n - 1, min(16, n)).astype(int)
    cv2.imwrite(str(folder / "gallery.png"), grid([overlay(split[int(i)], {m: preds[m][i] for m in shown}, parents, span) for i in pick], 8))
    worst = []
    for m in preds:
        for i in np.argsort(-errors[m])[:4]:
            tile = overlay(split[int(i)], {m: preds[m][i]}, parents, span)
            cv2.putText(tile, f"{m} {errors[m][i]:.0f} mm", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
            worst.append(tile)
    cv2.imwrite(str(folder / "worst.png"), grid(worst, 8))
    if "seq" in ests:
        est = ests["seq"]
        d = prepared[(est.cfg.input_px, est.cfg.gate_mm, tuple(est.cfg.floor_band))]
        i = int(np.argmax(errors["para"] - errors["seq"])) if "para" in errors else 0
        cv2.imwrite(str(folder / "seq_refinement.png"), seq_refinement(est, d, split[i], i, parents, span))
    rows = [(m, results["methods"][m]) for m in METHODS if m in results["methods"]]
    md = [f"# {obj}: synthetic test split ({n} frames, preset {preset})", "",
          "Mean keypoint error in mm over all keypoints and frames (the paper's metric), median and worst frame; "
          "FPS of the network at batch 1 and 64 on this machine; full frames: through detection on the test_full split.", "",
          *table(rows, "nyu14" in skel.subsets), "",
          "![largest error](cdf_max.png) ![mean error](cdf_mean.png)", "", "![per keypoint](per_keypoint.png)", "",
          "Overlays: ground truth black, baseline blue, para red, seq green.", "", "![gallery](gallery.png)", "",
          "Worst frames per method:", "", "![worst](worst.png)", ""]
    if "seq" in ests:
        md += ["seq's keypoint-by-keypoint refinement of one frame:", "", "![seq](seq_refinement.png)", ""]
    (folder / "report.md").write_text("\n".join(md))
    (folder / "results.json").write_text(json.dumps(results, indent=1))
    return results
