"""A folder of 16-bit PNG or TIFF depth frames (mm), sorted by name; timestamps from a sidecar."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from infer.readers.base import Recording, check_frames, read_timestamps, write_timestamps

SUFFIXES = {".png": "png", ".tif": "tiff", ".tiff": "tiff"}


def frame_files(folder: Path) -> list[Path]:
    """The folder's frames of its most common image kind, sorted by name (zero-padded or not)."""
    files = [f for f in folder.iterdir() if f.suffix.lower() in SUFFIXES]
    if not files:
        raise ValueError(f"{folder}: no .png or .tif(f) frames; expected a folder of 16-bit depth images")
    kinds = [SUFFIXES[f.suffix.lower()] for f in files]
    kind = max(set(kinds), key=kinds.count)
    files = [f for f, k in zip(files, kinds, strict=True) if k == kind]
    return sorted(files, key=lambda f: (len(f.stem), f.stem))


def load_image(f: Path) -> np.ndarray:
    """One (H, W) uint16 frame; a clear line for anything else."""
    if SUFFIXES[f.suffix.lower()] == "tiff":
        import tifffile

        try:
            img = tifffile.imread(f)
        except Exception as err:  # tifffile raises many kinds on a damaged file
            raise ValueError(f"{f}: not a readable TIFF ({type(err).__name__}: {err})") from None
    else:
        img = cv2.imread(str(f), cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)
        if img is None:
            raise ValueError(f"{f}: not a readable PNG")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ValueError(f"{f}: {img.dtype} image of shape {img.shape}; expected single-channel 16-bit depth in mm")
    return img


class FrameFolder(Recording):
    """Frames read one file at a time, so a chunk costs only its own frames' memory."""

    def __init__(self, folder: Path):
        self.path = folder
        self.files = frame_files(folder)
        self.shape = load_image(self.files[0]).shape
        self.timestamps = read_timestamps(folder, len(self.files))

    def __len__(self) -> int:
        return len(self.files)

    def _read(self, start: int, stop: int) -> np.ndarray:
        out = np.empty((stop - start, *self.shape), np.uint16)
        for i, f in enumerate(self.files[start:stop]):
            img = load_image(f)
            if img.shape != self.shape:
                raise ValueError(f"{f}: frame of {img.shape[1]}x{img.shape[0]}, expected {self.shape[1]}x{self.shape[0]} like the first")
            out[i] = img
        return out


def write_frames(folder: Path, frames: np.ndarray, timestamps: np.ndarray | None = None, kind: str = "png") -> Path:
    """Write (N, H, W) uint16 frames as ``folder/000000.png`` (or .tiff) and ``timestamps.txt``."""
    frames = check_frames(folder, frames)
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        if kind == "tiff":
            import tifffile

            tifffile.imwrite(folder / f"{i:06d}.tiff", f, compression="zlib")
        else:
            cv2.imwrite(str(folder / f"{i:06d}.png"), f, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    write_timestamps(folder, timestamps)
    return folder
