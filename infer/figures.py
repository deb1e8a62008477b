"""The report's pictures: cumulative error curves, per-keypoint bars, overlays and galleries."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from synth.camera import Intrinsics, project  # noqa: E402
from synth.preview import depth_to_colour, draw_skeleton  # noqa: E402
from train.methods import GROUND_TRUTH_COLOUR, METHODS  # noqa: E402
from train.models import Seq  # noqa: E402


def _rgb(method: str) -> np.ndarray:
    return np.array(METHODS[method].colour[::-1]) / 255


def curve_range(errors: dict[str, np.ndarray]) -> float:
    """The x-range of a cumulative curve: up to where the worst method reaches 99% (rounded up), so
    the fish's 1-3 mm errors are not squeezed into the left edge of a 0-80 mm axis."""
    top = max(float(np.percentile(e, 99)) for e in errors.values())
    for step in (1, 2, 5, 10, 20):
        if top <= 10 * step:
            return float(step * np.ceil(top / step + 1e-9))
    return 80.0


def curves(errors: dict[str, np.ndarray], path: Path, title: str, x_max: float | None = None) -> float:
    """Fraction of frames whose error is within D, D from 0 to ``x_max`` (default :func:`curve_range`)."""
    x_max = x_max or curve_range(errors)
    d = np.linspace(0, x_max, 161)
    plt.figure(figsize=(5, 4))
    for m, e in errors.items():
        plt.plot(d, [(e <= x).mean() * 100 for x in d], label=METHODS[m].label, color=_rgb(m))
    plt.xlabel("distance threshold D (mm)")
    plt.ylabel("frames within D (%)")
    plt.title(title)
    plt.grid(alpha=0.3)
    plt.legend(fontsize=7)
    plt.tight_layout()
    plt.savefig(path, dpi=110)
    plt.close()
    return x_max


def per_keypoint_plot(per_kp: dict[str, np.ndarray], names: list[str], path: Path) -> None:
    plt.figure(figsize=(max(6, 0.35 * len(names) * len(per_kp) / 2), 4))
    width = 0.8 / len(per_kp)
    for j, (m, e) in enumerate(per_kp.items()):
        plt.bar(np.arange(len(names)) + j * width, e, width, label=METHODS[m].label, color=_rgb(m))
    plt.xticks(np.arange(len(names)) + 0.4 - width / 2, names, rotation=70, fontsize=7)
    plt.ylabel("mean error (mm)")
    plt.legend(fontsize=7)
    plt.tight_layout()
    plt.savefig(path, dpi=110)
    plt.close()


def overlay(sample: dict[str, np.ndarray], preds: dict[str, np.ndarray], parents: list[int], span: float, tile: int = 192) -> np.ndarray:
    """The stored crop in false colour with ground truth (black) and each method's keypoints projected."""
    k = Intrinsics.from_array(sample["intrinsics"])
    img = cv2.resize(depth_to_colour(sample["depth"], float(sample["center"][2]), span), (tile, tile), interpolation=cv2.INTER_NEAREST)
    scale = tile / sample["depth"].shape[1]
    img = draw_skeleton(img, project(k, sample["keypoints"]), parents, colour=GROUND_TRUTH_COLOUR, scale=scale)
    for m, p in preds.items():
        img = draw_skeleton(img, project(k, p), parents, colour=METHODS[m].colour, scale=scale)
    return img


def grid(tiles: list[np.ndarray], cols: int) -> np.ndarray:
    rows = -(-len(tiles) // cols)
    h, w = tiles[0].shape[:2]
    out = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        out[r * h : (r + 1) * h, c * w : (c + 1) * w] = t
    return out


def label(tile: np.ndarray, text: str) -> np.ndarray:
    cv2.putText(tile, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    return tile


def stage_label(model: Seq, upto: int) -> str:
    """A refinement tile's name: para, or the stage last applied (with its sweep when there are several)."""
    if upto == 0:
        return "para"
    sweep, t = divmod(upto - 1, len(model.parents))
    return f"stage {t + 1}" if model.sweeps == 1 else f"sweep {sweep + 1} stage {t + 1}"


def seq_refinement(model: Seq, image: torch.Tensor, center: torch.Tensor, cube_mm: float, sample: dict[str, np.ndarray],
                   parents: list[int], span: float) -> np.ndarray:
    """One frame after para and after each seq stage: the paper's keypoint-by-keypoint figure."""
    tiles = []
    with torch.no_grad():
        for upto in range(len(model.stages) + 1):
            out = model(image, center, upto=upto)
            mm = (out.double() * cube_mm / 2 + center[:, None].double()).numpy()[0]
            tiles.append(label(overlay(sample, {"seq" if upto else "para": mm}, parents, span, 160), stage_label(model, upto)))
    return grid(tiles, min(len(tiles), 8))
