"""Depth recordings through one interface (:class:`Recording`), the reader chosen by what the path is:
a folder of 16-bit PNG/TIFF frames, a .npy/.npz stack, raw uint16 .dat frames (size needed), FFV1
video (.mkv/.avi) or a RealSense .bag."""

from __future__ import annotations

from pathlib import Path

from infer.readers.base import Recording

KINDS = "a folder of 16-bit PNG/TIFF frames, .npy, .npz, .dat (with --size WxH), .mkv/.avi (FFV1) or .bag"


def parse_size(text: str | None) -> tuple[int, int] | None:
    """'512x424' -> (512, 424); None stays None."""
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"size {text!r}: expected WxH in pixels, e.g. 512x424") from None
    if w <= 0 or h <= 0:
        raise ValueError(f"size {text!r}: expected positive WxH")
    return w, h


def open_recording(path: str | Path, size: tuple[int, int] | str | None = None) -> Recording:
    """The recording at ``path``; ``size`` (W, H) or 'WxH' only for raw .dat frames."""
    path = Path(path)
    if isinstance(size, str):
        size = parse_size(size)
    if not path.exists():
        raise ValueError(f"{path}: no such file or folder; expected {KINDS}")
    suffix = path.suffix.lower()
    if path.is_dir():
        from infer.readers.frames import FrameFolder

        return FrameFolder(path)
    if suffix in (".npy", ".npz"):
        from infer.readers.stack import Stack

        return Stack(path)
    if suffix in (".dat", ".raw", ".bin"):
        from infer.readers.raw import RawFrames

        return RawFrames(path, size)
    if suffix in (".mkv", ".avi", ".mov", ".nut"):
        from infer.readers.video import Video

        return Video(path)
    if suffix == ".bag":
        from infer.readers.bag import Bag

        return Bag(path)
    raise ValueError(f"{path}: unknown recording kind {suffix!r}; expected {KINDS}")


__all__ = ["Recording", "open_recording", "parse_size"]
