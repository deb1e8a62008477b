"""The one reader interface: a recording of uint16 depth frames in mm, read in bounded chunks."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from synth.camera import Intrinsics

TIMESTAMP_FILES = ("timestamps.txt", "depth_ts.txt", "timestamps.csv")


class Recording:
    """A depth recording: ``len()`` frames of ``shape`` (H, W) uint16 mm, optional ``timestamps``
    (N,) seconds and ``intrinsics``. Subclasses implement :meth:`_read`."""

    path: Path
    shape: tuple[int, int]
    timestamps: np.ndarray | None = None
    intrinsics: Intrinsics | None = None

    def __len__(self) -> int:
        raise NotImplementedError

    def _read(self, start: int, stop: int) -> np.ndarray:
        """Frames ``start <= t < stop`` (n, H, W) uint16; bounds already checked."""
        raise NotImplementedError

    def read(self, start: int, stop: int) -> np.ndarray:
        """Frames ``start <= t < stop`` (clipped to the recording) as (n, H, W) uint16."""
        start, stop = max(0, start), min(len(self), stop)
        if stop <= start:
            return np.zeros((0, *self.shape), np.uint16)
        out = self._read(start, stop)
        if out.shape != (stop - start, *self.shape):
            raise ValueError(f"{self.path}: frames {start}-{stop} read as {out.shape}, expected {(stop - start, *self.shape)}")
        return out

    def chunks(self, start: int = 0, size: int = 64) -> Iterator[tuple[int, np.ndarray]]:
        """(first frame index, frames (n, H, W) uint16) for consecutive chunks from ``start``."""
        for s in range(start, len(self), size):
            yield s, self.read(s, s + size)

    def close(self) -> None:
        """Release file handles (no-op for readers that hold none)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.path}, {len(self)} frames of {self.shape[1]}x{self.shape[0]})"


def check_frames(path: Path, frames: np.ndarray) -> np.ndarray:
    """(N, H, W) uint16 for a writer; one clear line otherwise."""
    frames = np.asarray(frames)
    if frames.ndim != 3 or frames.dtype != np.uint16:
        raise ValueError(f"{path}: expected frames (N, H, W) uint16 mm, got {frames.shape} {frames.dtype}")
    return frames


def read_timestamps(folder: Path, n: int, names: tuple[str, ...] = TIMESTAMP_FILES) -> np.ndarray | None:
    """Seconds (n,) from the first sidecar in ``folder`` found (one number a line, or the last
    number of each line; values over 1e6 per second of span are taken as microseconds or ns)."""
    for name in names:
        f = folder / name
        if f.is_file():
            return parse_timestamps(f, n)
    return None


def parse_timestamps(f: Path, n: int) -> np.ndarray:
    """Timestamps (n,) seconds from a text file of one row per frame."""
    rows = [line.replace(",", " ").split() for line in f.read_text().splitlines() if line.strip() and not line.startswith("#")]
    try:
        ts = np.array([float(r[-1]) for r in rows], np.float64)
    except ValueError as err:
        raise ValueError(f"{f}: expected one number per line (seconds), {err}") from None
    if len(ts) != n:
        raise ValueError(f"{f}: {len(ts)} timestamps for {n} frames; expected one per frame")
    return to_seconds(ts)


def to_seconds(ts: np.ndarray) -> np.ndarray:
    """Timestamps in s, ms, us or ns -> seconds, by the typical step (a 1-1000 fps recording)."""
    if len(ts) < 2:
        return ts
    step = float(np.median(np.diff(ts)))
    for scale in (1.0, 1e-3, 1e-6, 1e-9):
        if step * scale <= 2.0:
            return ts * scale
    return ts


def write_timestamps(folder: Path, timestamps: np.ndarray | None, name: str = "timestamps.txt") -> None:
    if timestamps is not None:
        (folder / name).write_text("".join(f"{t:.6f}\n" for t in timestamps))
