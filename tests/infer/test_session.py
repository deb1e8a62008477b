"""Session files: chunks -> HDF5 + CSV; nothing incomplete looks complete; resume checks its meta."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from infer.session import SessionMeta, SessionWriter, read_session, write_hdf5
from infer.smoothing import savgol

NAMES = ["head", "neck", "tail"]


def _meta(frames: int = 10, chunk: int = 4) -> SessionMeta:
    return SessionMeta(recording="rec.npy", frames=frames, run="runs/mouse/para", keypoint_names=NAMES, parents=[-1, 0, 1],
                       intrinsics=[570.3, 570.3, 320.0, 240.0, 640, 480], cube_mm=150.0, chunk=chunk, settings={"fg_mm": 10.0})


def _chunk(start: int, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    found = rng.random(n) > 0.3
    kp = np.where(found[:, None, None], rng.normal(0, 50, (n, 3, 3)) + [0, 0, 600], np.nan).astype(np.float32)
    return {"frame": np.arange(start, start + n), "timestamp": np.arange(start, start + n) / 30.0, "found": found,
            "confidence": np.where(found, 0.9, 0.0).astype(np.float32), "center": kp.mean(1),
            "keypoints_raw": kp, "state_center": np.zeros(3)}


def _write(out: Path, rng: np.random.Generator, stop: int | None = None) -> tuple[SessionWriter, list[dict]]:
    w = SessionWriter(out, "s", _meta(), resume=False)
    parts = [_chunk(s, min(4, 10 - s), rng) for s in (0, 4, 8)]
    for p in parts[:stop]:
        w.write_chunk(int(p["frame"][0]), p)
    return w, parts


def test_chunks_become_hdf5_and_csv(tmp_path: Path) -> None:
    w, parts = _write(tmp_path, np.random.default_rng(0))
    h5, csv_path = w.finish(smooth=True)
    data, attrs = read_session(h5)
    raw = np.concatenate([p["keypoints_raw"] for p in parts])
    np.testing.assert_array_equal(data["keypoints_raw"], raw)
    np.testing.assert_array_equal(data["found"], np.concatenate([p["found"] for p in parts]))
    np.testing.assert_allclose(data["keypoints"], savgol(raw), atol=1e-4)
    assert data["keypoints_one_euro"].shape == raw.shape and "state_center" not in data
    assert list(attrs["keypoint_names"]) == NAMES and list(attrs["parents"]) == [-1, 0, 1] and attrs["cube_mm"] == 150.0
    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) == 10 and list(rows[0])[:7] == ["frame", "timestamp", "found", "confidence", "head_x", "head_y", "head_z"]
    for i, r in enumerate(rows):
        if data["found"][i]:
            assert abs(float(r["tail_z"]) - data["keypoints"][i, 2, 2]) < 0.006
            assert abs(float(r["neck_x_raw"]) - raw[i, 1, 0]) < 0.006
        else:
            assert r["head_x"] == "" and r["found"] == "0"
    assert not (tmp_path / "s.partial").exists() and not list(tmp_path.glob("*.tmp"))


def test_no_smoothing_keeps_the_raw_track(tmp_path: Path) -> None:
    w, _ = _write(tmp_path, np.random.default_rng(1))
    data, _ = read_session(w.finish(smooth=False)[0])
    np.testing.assert_array_equal(data["keypoints"], data["keypoints_raw"])
    assert "keypoints_one_euro" not in data


def test_incomplete_session_is_not_finished(tmp_path: Path) -> None:
    w, _ = _write(tmp_path, np.random.default_rng(2), stop=2)
    assert w.next_frame() == 8
    with pytest.raises(ValueError, match="frames from 8 of 10 are missing"):
        w.finish()
    assert not (tmp_path / "s.h5").exists() and not (tmp_path / "s.csv").exists()


def test_resume_continues_and_checks_its_meta(tmp_path: Path) -> None:
    _write(tmp_path, np.random.default_rng(3), stop=2)
    (tmp_path / "s.partial" / "chunk_000000008.npz").write_bytes(b"PK\x03\x04 cut")  # renamed, then a power cut
    again = SessionWriter(tmp_path, "s", _meta(), resume=True)
    assert again.next_frame() == 8 and not (tmp_path / "s.partial" / "chunk_000000008.npz").exists()
    with pytest.raises(ValueError) as err:
        SessionWriter(tmp_path, "s", _meta(chunk=5), resume=True)
    assert "other chunk" in str(err.value) and "without --resume" in str(err.value)
    fresh = SessionWriter(tmp_path, "s", _meta(), resume=False)
    assert fresh.next_frame() == 0


def test_nwb_export_holds_the_session_in_metres_with_its_skeleton(tmp_path: Path) -> None:
    pytest.importorskip("ndx_pose")  # the nwb extra; CI's dev install has it
    from pynwb import NWBHDF5IO

    from infer.nwb import write_nwb

    rng = np.random.default_rng(0)
    n, names, parents = 12, ["head", "neck", "back"], [-1, 0, 1]
    kp = rng.uniform(-200, 900, (n, 3, 3)).astype(np.float32)
    kp[4] = np.nan  # a frame not found
    data = {"frame": np.arange(n), "timestamp": np.arange(n) / 30.0, "found": np.isfinite(kp[:, 0, 0]),
            "confidence": rng.uniform(0, 1, n).astype(np.float32), "center": kp.mean(1), "keypoints_raw": kp, "keypoints": kp}
    meta = SessionMeta("rec.npy", n, "runs/mouse/seq-fast", names, parents, [570.3, 570.3, 320.0, 240.0, 640, 480], 150.0, 128)
    h5 = write_hdf5(tmp_path / "s.h5", data, meta, {})
    path = write_nwb(h5)
    with NWBHDF5IO(str(path), "r") as io:
        f = io.read()
        pose = f.processing["behavior"]["PoseEstimation"]
        for j, name in enumerate(names):
            s = pose.pose_estimation_series[name]
            np.testing.assert_allclose(s.data[:], kp[:, j] / 1000.0, rtol=1e-6)  # mm -> m, NaN kept
            np.testing.assert_allclose(s.timestamps[:], data["timestamp"])
            np.testing.assert_allclose(s.confidence[:], data["confidence"])
        assert list(pose.skeleton.nodes[:]) == names
        assert pose.skeleton.edges[:].tolist() == [[0, 1], [1, 2]]  # parent -> child
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.h5", "s.nwb"]  # no partial file left
