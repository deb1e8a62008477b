"""PNG grid of a split's samples: depth in false colour with the labelled skeleton on top."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from synth.shards import Split

TILE = 192


def depth_to_colour(depth_mm: np.ndarray, center_mm: float, span_mm: float) -> np.ndarray:
    """uint16 depth -> BGR: near red, far blue over ``center +- span/2``; holes black."""
    norm = np.clip((depth_mm.astype(np.float32) - (center_mm - span_mm / 2)) / span_mm, 0, 1)
    img = cv2.applyColorMap((255 * (1 - norm)).astype(np.uint8), cv2.COLORMAP_JET)
    img[depth_mm == 0] = 0
    return img


def draw_skeleton(img: np.ndarray, uv: np.ndarray, parents: list[int], visible: np.ndarray | None = None,
                  colour: tuple[int, int, int] = (255, 255, 255), scale: float = 1.0) -> np.ndarray:
    """Bones as lines, keypoints as dots (hollow when not visible); uv in the image's pixels."""
    pts = [(int(round((u + 0.5) * scale - 0.5)), int(round((v + 0.5) * scale - 0.5))) for u, v in uv]
    for t, p in enumerate(parents):
        if p >= 0:
            cv2.line(img, pts[t], pts[p], colour, 1, cv2.LINE_AA)
    for t, pt in enumerate(pts):
        filled = visible is None or bool(visible[t])
        cv2.circle(img, pt, 3, colour, -1 if filled else 1, cv2.LINE_AA)
    return img


def write_preview(folder: Path, out: Path, n: int = 16) -> Path:
    """Write a grid of the first ``n`` samples of the split in ``folder`` to ``out``."""
    split = Split(folder)
    n = min(n, len(split))
    parents = split.manifest["parents"]
    span = split.manifest["settings"]["cube_mm"] * split.manifest["settings"]["crop_margin"]
    tiles = []
    for i in range(n):
        s = split[i]
        img = depth_to_colour(s["depth"], float(s["center"][2]), span)
        img = cv2.resize(img, (TILE, TILE), interpolation=cv2.INTER_NEAREST)
        tiles.append(draw_skeleton(img, s["uv"], parents, s["visible"], scale=TILE / s["depth"].shape[1]))
    cols = min(n, 8)
    rows = math.ceil(n / cols)
    grid = np.zeros((rows * TILE, cols * TILE, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        grid[r * TILE : (r + 1) * TILE, c * TILE : (c + 1) * TILE] = tile
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), grid)
    return out
