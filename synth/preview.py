"""PNG grids of a split's samples: crops in false colour with the labelled skeleton on top, or
(``full``) the full frames as a depth camera shows them, near bright and far dark, with the arena
kind, the camera and the frame's status written on each."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from synth.arenas import CAMERA_CODES, KINDS, STATUS_NAME
from synth.shards import Split

TILE = 192
FULL_TILE = 320  # width of a full frame's tile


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
        if np.all(np.isfinite(s["uv"])):  # absent frames have no skeleton
            draw_skeleton(img, s["uv"], parents, s["visible"], scale=TILE / s["depth"].shape[1])
        tiles.append(img)
    cols = min(n, 8)
    rows = math.ceil(n / cols)
    grid = np.zeros((rows * TILE, cols * TILE, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        grid[r * TILE : (r + 1) * TILE, c * TILE : (c + 1) * TILE] = tile
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), grid)
    return out


def frame_to_grey(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 depth -> BGR grey, near bright and far dark over the frame's 1st-99th percentile;
    holes black, as depth viewers show a frame."""
    valid = depth_mm > 0
    if not valid.any():
        return np.zeros((*depth_mm.shape, 3), np.uint8)
    lo, hi = np.percentile(depth_mm[valid], [1, 99])
    norm = np.clip((hi - depth_mm.astype(np.float32)) / max(hi - lo, 1.0), 0, 1)
    grey = (40 + 215 * norm).astype(np.uint8)
    grey[~valid] = 0
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def _caption(s: dict[str, np.ndarray]) -> str:
    arena = KINDS[int(s["arena"])] if "arena" in s and int(s["arena"]) < len(KINDS) else ""
    camera = CAMERA_CODES[int(s["camera"])] if "camera" in s and int(s["camera"]) < len(CAMERA_CODES) else ""
    status = STATUS_NAME.get(int(s.get("status", 0)), "")
    return " ".join(x for x in (arena, camera.replace("realsense-", "rs-"), status) if x)


def full_tile(s: dict[str, np.ndarray], parents: list[int], width: int = FULL_TILE) -> np.ndarray:
    """One full frame as a tile ``width`` wide: grey depth, the skeleton (when present), a caption."""
    h, w = s["full"].shape
    scale = width / w
    img = cv2.resize(frame_to_grey(s["full"]), (width, int(round(h * scale))), interpolation=cv2.INTER_AREA)
    if int(s.get("present", 1)) and np.all(np.isfinite(s["uv_frame"])):
        _thin_skeleton(img, s["uv_frame"] * scale + (scale - 1) / 2, parents)
    cv2.putText(img, _caption(s), (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (60, 255, 60), 1)
    return img


def _thin_skeleton(img: np.ndarray, uv: np.ndarray, parents: list[int]) -> None:
    """Bones as 1-px lines and keypoints as small dots, so a small animal stays visible under them."""
    pts = [(int(round(u)), int(round(v))) for u, v in uv]
    for t, p in enumerate(parents):
        if p >= 0:
            cv2.line(img, pts[t], pts[p], (40, 200, 255), 1)
    for pt in pts:
        cv2.circle(img, pt, 1, (0, 120, 255), -1)


OVERLAY_RGB = ((255, 200, 40), (255, 120, 0), (60, 255, 60))  # bones, keypoints, captions


def save_png(path: Path, bgr: np.ndarray) -> None:
    """A PNG on a fixed palette, 64 greys and the overlay's colours (no dithering): grey depth
    frames keep their look in a few hundred kB."""
    from PIL import Image

    greys = [(g, g, g) for g in np.linspace(0, 255, 64).astype(int)]
    palette = Image.new("P", (1, 1))
    palette.putpalette([c for rgb in (*greys, *OVERLAY_RGB) for c in rgb] + [0] * 3 * (256 - 64 - len(OVERLAY_RGB)))
    img = Image.fromarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)).quantize(palette=palette, dither=Image.Dither.NONE)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, optimize=True)


def write_full_preview(folder: Path, out: Path, n: int = 12, cols: int = 4, width: int = FULL_TILE) -> Path:
    """Write a grid of the first ``n`` full frames of the split in ``folder`` (made with
    ``full_frame=true`` or as sequences) to ``out``; frames are spread over the split."""
    split = Split(folder)
    if "full" not in split.keys:
        raise ValueError(f"{folder}: its samples hold no full frames; render it with full_frame=true")
    parents = split.manifest["parents"]
    idx = np.linspace(0, len(split) - 1, min(n, len(split))).round().astype(int)
    tiles = [full_tile(split[int(i)], parents, width) for i in idx]
    th = max(t.shape[0] for t in tiles)
    rows = math.ceil(len(tiles) / cols)
    grid = np.zeros((rows * th, min(cols, len(tiles)) * width, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        grid[r * th : r * th + tile.shape[0], c * width : (c + 1) * width] = tile
    save_png(out, grid)
    return out


def empty_samples(folder: Path, least: float = 0.01) -> int:
    """How many samples of a split show the object on under ``least`` of their crop (after the
    sensor model: out of range counts as missing)."""
    split = Split(folder)
    if "fill" not in split.keys:
        return 0
    return int((split.batch(np.arange(len(split)), keys=("fill",))["fill"] < least).sum())
