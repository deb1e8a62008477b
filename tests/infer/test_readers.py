"""Every reader round-trips a file its own writer made; bad files give one clear line."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from infer.readers import open_recording, parse_size
from infer.readers.bag import write_bag
from infer.readers.frames import write_frames
from infer.readers.raw import write_raw
from infer.readers.stack import write_stack
from infer.readers.video import write_video
from infer.track import resolve_intrinsics
from synth.camera import Intrinsics

N, H, W = 11, 24, 32
K = Intrinsics(40.0, 41.0, 15.5, 11.5, W, H)


@pytest.fixture(scope="module")
def frames() -> np.ndarray:
    """Depth-like frames: a ramp plus noise over the full uint16 range's low end, some holes."""
    rng = np.random.default_rng(0)
    f = (600 + 30 * np.arange(N)[:, None, None] + rng.integers(0, 4000, (N, H, W))).astype(np.uint16)
    f[rng.random(f.shape) < 0.05] = 0
    f[0, 0, 0] = 65535
    return f


STAMPS = np.arange(N) / 30.0 + 0.5

WRITERS = {
    "png": lambda p, f: write_frames(p / "png", f, STAMPS, "png"),
    "tiff": lambda p, f: write_frames(p / "tiff", f, STAMPS, "tiff"),
    "npy": lambda p, f: write_stack(p / "rec.npy", f, STAMPS),
    "npz": lambda p, f: write_stack(p / "rec.npz", f, STAMPS),
    "dat": lambda p, f: write_raw(p / "rec.dat", f, STAMPS),
    "mkv": lambda p, f: write_video(p / "rec.mkv", f),
    "avi": lambda p, f: write_video(p / "rec.avi", f),
    "bag": lambda p, f: write_bag(p / "rec.bag", f, K, STAMPS),
}


@pytest.mark.parametrize("kind", list(WRITERS))
def test_round_trip(kind: str, frames: np.ndarray, tmp_path: Path) -> None:
    path = WRITERS[kind](tmp_path, frames)
    rec = open_recording(path, size=(W, H))
    assert len(rec) == N and rec.shape == (H, W)
    assert np.array_equal(rec.read(0, N), frames)
    chunks = list(rec.chunks(0, 4))
    assert [s for s, _ in chunks] == [0, 4, 8] and max(len(c) for _, c in chunks) == 4
    assert np.array_equal(np.concatenate([c for _, c in chunks]), frames)
    assert np.array_equal(rec.read(7, 9), frames[7:9])  # random access (a seek, for video)
    assert np.array_equal(rec.read(2, 5), frames[2:5])  # and backwards
    expected = np.arange(N) / 30.0 if kind in ("mkv", "avi") else STAMPS - (0.5 if kind == "bag" else 0)
    np.testing.assert_allclose(rec.timestamps, expected, atol=1e-6)  # video: nominal; bag: from its first message
    assert rec.intrinsics == (K if kind == "bag" else None)
    rec.close()


def test_timestamps_in_microseconds_become_seconds(frames: np.ndarray, tmp_path: Path) -> None:
    write_raw(tmp_path / "rec.dat", frames)
    (tmp_path / "depth_ts.txt").write_text("".join(f"{i} {1_000_000 + 33_333 * i}\n" for i in range(N)))
    rec = open_recording(tmp_path / "rec.dat", size="32x24")
    np.testing.assert_allclose(np.diff(rec.timestamps), 0.033333, atol=1e-9)


def test_bag_depth_units_convert_to_mm(frames: np.ndarray, tmp_path: Path) -> None:
    """A RealSense D405 stores 0.1 mm units: frames come back in mm, rounded."""
    rec = open_recording(write_bag(tmp_path / "d405.bag", frames, K, units_m=0.0001))
    assert np.array_equal(rec.read(0, N), np.round(frames * 0.1).astype(np.uint16))


def _one_line(err: pytest.ExceptionInfo, *parts: str) -> None:
    msg = str(err.value)
    assert "\n" not in msg and all(p in msg for p in parts), msg


def test_truncated_video(frames: np.ndarray, tmp_path: Path) -> None:
    path = write_video(tmp_path / "rec.mkv", frames)
    data = path.read_bytes()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(data[: len(data) * 6 // 10])
    rec = open_recording(cut)
    with pytest.raises(ValueError) as err:
        rec.read(0, N)
    _one_line(err, str(cut), "cut short", f"of the {N} frames")


def test_truncated_avi(frames: np.ndarray, tmp_path: Path) -> None:
    data = write_video(tmp_path / "rec.avi", frames).read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) * 6 // 10])
    with pytest.raises(ValueError) as err:
        open_recording(cut).read(0, N)
    _one_line(err, str(cut), "cut short")


def test_dat_not_a_multiple_of_the_frame(frames: np.ndarray, tmp_path: Path) -> None:
    path = write_raw(tmp_path / "rec.dat", frames)
    with open(path, "ab") as f:
        f.write(b"\0" * 100)
    with pytest.raises(ValueError) as err:
        open_recording(path, size=(W, H))
    _one_line(err, str(path), f"{N * H * W * 2 + 100} bytes", f"{W}x{H}", f"{H * W * 2} bytes each")
    with pytest.raises(ValueError) as err:
        open_recording(write_raw(tmp_path / "ok.dat", frames))
    _one_line(err, "ok.dat", "--size WxH")


@pytest.mark.parametrize("make,match", [
    (lambda p: cv2.imwrite(str(p / "a" / "0.png"), np.zeros((8, 8), np.uint8)) and p / "a", "expected single-channel 16-bit"),
    (lambda p: np.save(p / "flat.npy", np.zeros((8, 8), np.uint16)) or p / "flat.npy", "expected frames (T, H, W)"),
    (lambda p: (p / "x.bag").write_bytes(b"#ROSBAG V2.0\nnonsense") and p / "x.bag", "not a readable ROS 1 bag"),
    (lambda p: (p / "x.mkv").write_bytes(b"\0" * 64) and p / "x.mkv", "not a readable video"),
    (lambda p: (p / "x.mp3").write_bytes(b"\0") and p / "x.mp3", "unknown recording kind"),
    (lambda p: p / "missing.npy", "no such file"),
    (lambda p: (p / "e").mkdir() or p / "e", "no .png or .tif"),
])
def test_bad_files(make, match: str, tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    path = make(tmp_path)
    with pytest.raises(ValueError) as err:
        open_recording(path)
    _one_line(err, str(path), match)


def test_intrinsics_precedence(frames: np.ndarray, tmp_path: Path) -> None:
    bag = open_recording(write_bag(tmp_path / "rec.bag", frames, K))
    assert resolve_intrinsics(bag) == K  # the file's own
    assert resolve_intrinsics(bag, intrinsics="50,51,16,12") == Intrinsics(50, 51, 16, 12, W, H)
    stack = open_recording(write_stack(tmp_path / "s.npy", np.zeros((2, 480, 640), np.uint16)))
    assert resolve_intrinsics(stack, camera="primesense") == Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480)
    no_k = open_recording(write_bag(tmp_path / "nok.bag", frames, None))
    for rec, kw, parts in ((no_k, {}, ("nok.bag", "no intrinsics", "--camera NAME", "kinect2")),
                           (stack, {"camera": "kinect2"}, ("512x424", "640x480")),
                           (stack, {"camera": "nope"}, ("unknown", "primesense")),
                           (stack, {"intrinsics": "1,2,3"}, ("fx,fy,cx,cy",))):
        with pytest.raises(ValueError) as err:
            resolve_intrinsics(rec, **kw)
        _one_line(err, *parts)
    assert parse_size("512x424") == (512, 424)
    with pytest.raises(ValueError, match="WxH"):
        parse_size("512")
