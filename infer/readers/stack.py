"""A .npy (memory-mapped) or .npz stack of depth frames (T, H, W) in mm."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from infer.readers.base import Recording, check_frames, read_timestamps

NPZ_KEYS = ("depth", "frames", "arr_0")


def _check_stack(path: Path, a: np.ndarray) -> np.ndarray:
    if a.ndim != 3:
        raise ValueError(f"{path}: array of shape {a.shape}; expected frames (T, H, W)")
    if a.dtype != np.uint16 and not np.issubdtype(a.dtype, np.floating) and a.dtype not in (np.int32, np.uint32, np.int16):
        raise ValueError(f"{path}: dtype {a.dtype}; expected uint16 (or float) depth in mm")
    return a


class Stack(Recording):
    """.npy is memory-mapped (a chunk reads only its frames); an .npz member is read on open
    (zip members cannot be mapped), so keep long recordings as .npy. Float stacks are rounded to
    uint16 mm, NaN and negatives to 0 (no depth)."""

    def __init__(self, path: Path):
        self.path = path
        try:
            if path.suffix == ".npz":
                with np.load(path, allow_pickle=False) as z:
                    key = next((k for k in NPZ_KEYS if k in z.files), z.files[0] if len(z.files) == 1 else None)
                    if key is None:
                        raise ValueError(f"{path}: arrays {z.files}; expected one named {' or '.join(NPZ_KEYS)}")
                    self.data = z[key]
                    self.timestamps = np.asarray(z["timestamps"], np.float64) if "timestamps" in z.files else None
            else:
                self.data = np.load(path, mmap_mode="r", allow_pickle=False)
                self.timestamps = None
        except (OSError, zipfile.BadZipFile, EOFError) as err:
            raise ValueError(f"{path}: not a readable numpy file ({err})") from None
        _check_stack(path, self.data)
        self.shape = self.data.shape[1:]
        if self.timestamps is None:
            self.timestamps = read_timestamps(path.parent, len(self.data), (f"{path.stem}_timestamps.txt",))

    def __len__(self) -> int:
        return len(self.data)

    def _read(self, start: int, stop: int) -> np.ndarray:
        a = np.asarray(self.data[start:stop])
        if a.dtype == np.uint16:
            return a.copy()
        return np.clip(np.nan_to_num(np.round(a), nan=0.0), 0, 65535).astype(np.uint16)


def write_stack(path: Path, frames: np.ndarray, timestamps: np.ndarray | None = None) -> Path:
    """(T, H, W) uint16 as .npy, or as .npz with ``depth`` (and ``timestamps``) members."""
    frames = check_frames(path, frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        extra = {} if timestamps is None else {"timestamps": np.asarray(timestamps, np.float64)}
        np.savez_compressed(path, depth=frames, **extra)
    else:
        np.save(path, frames)
        if timestamps is not None:
            path.with_name(f"{path.stem}_timestamps.txt").write_text("".join(f"{t:.6f}\n" for t in timestamps))
    return path
