"""16-bit lossless video (FFV1 gray16le in .mkv or .avi) through PyAV; seekable, as FFV1 frames
written with ``gop_size=1`` are all key frames."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np

from infer.readers.base import Recording, check_frames

GRAY16 = ("gray16le", "gray16be")


def _fail(path: Path, err: Exception) -> ValueError:
    return ValueError(f"{path}: video could not be decoded ({type(err).__name__}: {err}); the file may be cut short")


class Video(Recording):
    """Frames decoded in order; a read that does not continue the last one seeks (to the key frame
    at or before it) and decodes forward. Timestamps: the stream's nominal frame times."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.container = av.open(str(path))
        except av.error.FFmpegError as err:
            raise ValueError(f"{path}: not a readable video ({err})") from None
        if not self.container.streams.video:
            raise ValueError(f"{path}: no video stream; expected 16-bit depth video (FFV1 gray16le)")
        st = self.stream = self.container.streams.video[0]
        fmt = st.codec_context.pix_fmt
        if fmt not in GRAY16:
            raise ValueError(f"{path}: pixel format {fmt}; expected 16-bit gray ({', '.join(GRAY16)}), e.g. FFV1 written by "
                             "ffmpeg -pix_fmt gray16le -c:v ffv1")
        self.rate = float(st.average_rate or st.guessed_rate or 30)
        self.shape = (st.height, st.width)
        n = st.frames or (round(self.container.duration / 1e6 * self.rate) if self.container.duration else 0)
        if n <= 0:
            raise ValueError(f"{path}: the video says nothing about its length (no frame count or duration)")
        self.n = n
        self.timestamps = np.arange(n) / self.rate
        self.t0 = st.start_time or 0
        self._frames = None
        self._next = -1

    def __len__(self) -> int:
        return self.n

    def _index(self, frame: av.VideoFrame) -> int:
        return round(float((frame.pts - self.t0) * self.stream.time_base) * self.rate)

    def _seek(self, start: int) -> None:
        try:
            self.container.seek(self.t0 + int(start / self.rate / self.stream.time_base), stream=self.stream, backward=True)
        except av.error.FFmpegError as err:
            raise _fail(self.path, err) from None
        self._frames = self.container.decode(self.stream)
        self._next = None  # unknown until the first decoded frame

    def _read(self, start: int, stop: int) -> np.ndarray:
        if self._frames is None or start != self._next:
            self._seek(start)
        out = np.empty((stop - start, *self.shape), np.uint16)
        i = start
        try:
            for frame in self._frames:
                t = self._index(frame)
                if t < start:
                    continue
                out[i - start] = frame.to_ndarray()
                i += 1
                if i == stop:
                    break
        except av.error.FFmpegError as err:
            raise _fail(self.path, err) from None
        if i < stop:
            raise ValueError(f"{self.path}: decoded {i} of the {self.n} frames its header promises; the file is cut short")
        self._next = stop
        return out

    def close(self) -> None:
        self.container.close()


def write_video(path: Path, frames: np.ndarray, fps: float = 30.0) -> Path:
    """(T, H, W) uint16 as lossless FFV1 gray16le, every frame a key frame (seekable)."""
    frames = check_frames(path, frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as c:
        st = c.add_stream("ffv1", rate=round(fps))
        st.width, st.height, st.pix_fmt = frames.shape[2], frames.shape[1], "gray16le"
        st.codec_context.gop_size = 1
        for f in frames:
            c.mux(st.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="gray16le")))
        c.mux(st.encode())
    return path
