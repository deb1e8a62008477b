"""Raw uint16 frames back to back (.dat), as Kinect v2 rodent rigs write them; the size W x H is
not in the file, so it is an argument; ``depth_ts.txt`` beside it gives the timestamps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from infer.readers.base import Recording, check_frames, parse_timestamps

TS_NAMES = ("depth_ts.txt", "timestamps.txt")


class RawFrames(Recording):
    """A memory map of (T, H, W) little-endian uint16."""

    def __init__(self, path: Path, size: tuple[int, int] | None):
        self.path = path
        if size is None:
            raise ValueError(f"{path}: raw frames carry no size; pass --size WxH (Kinect v2 depth: 512x424)")
        w, h = size
        frame_bytes = 2 * w * h
        nbytes = path.stat().st_size
        if nbytes == 0 or nbytes % frame_bytes:
            raise ValueError(f"{path}: {nbytes} bytes is not a whole number of {w}x{h} uint16 frames "
                             f"({frame_bytes} bytes each); check --size or whether the file was cut short")
        self.shape = (h, w)
        self.data = np.memmap(path, np.dtype("<u2"), "r", shape=(nbytes // frame_bytes, h, w))
        self.timestamps = None
        for name in (f"{path.stem}_ts.txt", *TS_NAMES):
            if (path.parent / name).is_file():
                self.timestamps = parse_timestamps(path.parent / name, len(self.data))
                break

    def __len__(self) -> int:
        return len(self.data)

    def _read(self, start: int, stop: int) -> np.ndarray:
        return np.array(self.data[start:stop], np.uint16)


def write_raw(path: Path, frames: np.ndarray, timestamps: np.ndarray | None = None) -> Path:
    """(T, H, W) uint16 as raw little-endian bytes, timestamps as ``depth_ts.txt`` beside it."""
    frames = check_frames(path, frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames.astype("<u2").tofile(path)
    if timestamps is not None:
        (path.parent / "depth_ts.txt").write_text("".join(f"{t:.6f}\n" for t in timestamps))
    return path
