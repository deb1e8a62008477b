"""The tracker on a rendered recording with ground truth: through the object's absence, resume after
a kill, two formats, bad inputs, and the command line's four outputs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import av
import numpy as np
import pytest

from infer.__main__ import main
from infer.estimator import PoseEstimator
from infer.readers import open_recording
from infer.readers.stack import write_stack
from infer.readers.synthetic import SyntheticRecording, render_sequence, write_formats
from infer.session import read_session
from infer.track import Tracker, TrackSettings, track, track_files
from infer.verify import Verifier
from synth.camera import Intrinsics
from train.config import resolve
from train.loop import train
from train.verifier import VerifierConfig

ABSENT = (12, 20)
N = 32
SMALL_CAMERA = ["camera.width=320", "camera.height=240", "camera.fx=285.15", "camera.fy=285.15", "camera.cx=160", "camera.cy=120"]


@pytest.fixture(scope="module")
def run(tiny_data: Path, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    train(resolve("mouse", "para", "tiny", [f"data={tiny_data}", f"runs={root}", "steps=150", "eval_every=150"]), progress=False)
    return root / "mouse" / "para-tiny"


@pytest.fixture(scope="module")
def seq(tmp_path_factory) -> tuple[SyntheticRecording, Path]:
    """32 frames at 320 x 240 (the tiny model's headings), the mouse out of view for frames 12-19."""
    rec = render_sequence("mouse", N, seed=3, absent=ABSENT, overrides=["placement.yaw=90", *SMALL_CAMERA])
    folder = tmp_path_factory.mktemp("seq")
    write_formats(rec, folder, ["npy", "png", "ffv1"])
    return rec, folder


def _track(seq, run: Path, out: Path, path: str = "recording.npy", **kw) -> dict:
    rec, folder = seq
    return track(open_recording(folder / path), PoseEstimator.load(run), rec.intrinsics, out, "s",
                 kw.pop("settings", TrackSettings(chunk=8)), progress=False, **kw)


def test_tracks_through_the_absence(seq, run: Path, tmp_path: Path) -> None:
    rec, _ = seq
    data, attrs = read_session(_track(seq, run, tmp_path)["h5"])
    np.testing.assert_array_equal(data["found"], rec.present)  # lost exactly while out of view, found again after
    assert (data["confidence"][~rec.present] < 0.5).all() and (data["confidence"][rec.present] >= 0.5).all()
    err = np.linalg.norm(data["keypoints_raw"] - rec.keypoints, axis=-1).mean(-1)[rec.present]
    est = PoseEstimator.load(run)
    per_frame = [est.estimate(f, rec.intrinsics) for f in rec.frames[rec.present]]
    pf_err = [np.linalg.norm(e.keypoints - g, axis=-1).mean() for e, g in zip(per_frame, rec.keypoints[rec.present], strict=True)]
    assert all(e.found for e in per_frame)
    # mm (tiny model); found 100%. Tracked crops are cut at the foreground blob's centre, per-frame ones at the
    # detector's: 11.7 against 10.0 mm with the cage-trained tiny model, so within 25% rather than equal
    assert err.mean() < 40 and err.mean() < 1.25 * np.mean(pf_err), (err.mean(), np.mean(pf_err))
    assert np.isnan(data["keypoints"][~rec.present]).all() and data["twists"].shape == (N, 5, 6)
    smooth_err = np.linalg.norm(data["keypoints"] - rec.keypoints, axis=-1).mean(-1)[rec.present]
    assert smooth_err.mean() < err.mean() + 0.5  # smoothing does not cost accuracy
    assert list(attrs["keypoint_names"]) == list(est.skel.keypoints)


def test_resume_after_kill_gives_the_same_file(seq, run: Path, tmp_path: Path) -> None:
    whole = _track(seq, run, tmp_path / "whole")["h5"]
    killed = _track(seq, run, tmp_path / "killed", stop_after_chunks=2)
    assert killed["h5"] is None and not (tmp_path / "killed" / "s.h5").exists()
    assert len(list((tmp_path / "killed" / "s.partial").glob("chunk_*.npz"))) == 2
    resumed = _track(seq, run, tmp_path / "killed", resume=True)
    assert resumed["frames"] == N - 16  # only the frames after the last whole chunk
    a, b = read_session(whole)[0], read_session(resumed["h5"])[0]
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert whole.read_bytes() == resumed["h5"].read_bytes()
    assert (tmp_path / "whole" / "s.csv").read_bytes() == (tmp_path / "killed" / "s.csv").read_bytes()


def test_formats_give_the_same_session(seq, run: Path, tmp_path: Path) -> None:
    a = read_session(_track(seq, run, tmp_path / "npy")["h5"])[0]
    for path in ("png", "recording.mkv"):
        b = read_session(_track(seq, run, tmp_path / path, path=path)["h5"])[0]
        for key in ("found", "keypoints_raw", "confidence"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{path} {key}")


def test_bad_input_leaves_nothing_complete(seq, run: Path, tmp_path: Path, capsys) -> None:
    _, folder = seq
    data = (folder / "recording.mkv").read_bytes()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "out"
    assert main(["track", str(cut), "--run", str(run), "--intrinsics", "285.15,285.15,160,120", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("error: ") and str(cut) in err and "cut short" in err
    assert not list(out.glob("*.h5")) and not list(out.glob("*.csv")) and not list(out.glob("*.mp4"))
    assert main(["track", str(folder / "recording.npy"), "--run", str(run), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "no intrinsics" in err and "--camera" in err
    assert not list(out.glob("*.h5"))


def test_command_line_writes_the_five_outputs(seq, run: Path, tmp_path: Path) -> None:
    rec, folder = seq
    code = main(["track", str(folder / "png"), "--run", str(run), "--intrinsics", "285.15,285.15,160,120", "--out", str(tmp_path),
                 "--chunk", "16", "--nwb"])
    assert code == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["png.csv", "png.h5", "png.mp4", "png.nwb", "png_summary.png"]
    with av.open(str(tmp_path / "png.mp4")) as c:
        frames = [f.to_ndarray(format="bgr24") for f in c.decode(video=0)]
    assert len(frames) == N and frames[0].shape == (240, 320, 3)
    data, attrs = read_session(tmp_path / "png.h5")
    np.testing.assert_allclose(data["timestamp"], rec.timestamps, atol=1e-6)  # from the folder's timestamps.txt
    np.testing.assert_allclose(attrs["intrinsics"], [285.15, 285.15, 160, 120, 320, 240])


def test_track_files_uses_the_camera_preset(seq, run: Path, tmp_path: Path) -> None:
    """A named camera whose resolution is not the recording's is a clear error, before any output."""
    _, folder = seq
    with pytest.raises(ValueError, match="primesense is 640x480 but .* has 320x240 frames"):
        track_files(folder / "recording.npy", run, tmp_path, camera="primesense", progress=False)
    assert not list(tmp_path.iterdir())


def _track_frames(frames: np.ndarray, rec: SyntheticRecording, run: Path, tmp_path: Path) -> dict:
    from infer.readers.stack import write_stack

    path = write_stack(tmp_path / "frames.npy", frames)
    return read_session(track(open_recording(path), PoseEstimator.load(run), rec.intrinsics, tmp_path / "out", "s",
                              TrackSettings(chunk=8), progress=False)["h5"])[0]


def test_sensor_speckle_is_not_an_object(seq, run: Path, tmp_path: Path) -> None:
    """Kinect v2-like noise (3 mm rms per pixel and frame, its sigma at 1.8 m; 1% flying pixels 5-30 cm nearer): the mouse is
    found exactly while in view, and nothing is reported while it is away."""
    rec, _ = seq
    rng = np.random.default_rng(5)
    noisy = rec.frames.astype(np.float32) + rng.normal(0, 3, rec.frames.shape)
    fly = rng.random(rec.frames.shape) < 0.01
    noisy[fly] -= rng.uniform(50, 300, fly.sum())
    noisy = np.where(rec.frames > 0, np.clip(noisy, 1, 65535), 0).astype(np.uint16)
    data = _track_frames(noisy, rec, run, tmp_path)
    np.testing.assert_array_equal(data["found"], rec.present)


def test_a_mouse_that_stops_is_tracked_and_one_that_leaves_is_not(seq, run: Path, tmp_path: Path) -> None:
    """The mouse walks for 6 frames, then sits still for 20 (the background, a per-pixel quantile of the
    clip, now holds its body), then vanishes for 6: found in the 26, at the moving frames' accuracy,
    and not in the last 6."""
    rec, _ = seq
    moving, still = np.arange(6), np.full(20, 5)
    empty = np.full(6, ABSENT[0])  # a frame of the same arena without the mouse
    order = np.concatenate([moving, still, empty])
    rng = np.random.default_rng(6)
    frames = rec.frames[order].astype(np.float32) + rng.normal(0, 2, (len(order), *rec.frames.shape[1:]))
    frames = np.where(rec.frames[order] > 0, frames, 0).astype(np.uint16)
    data = _track_frames(frames, rec, run, tmp_path)
    assert data["found"][:26].all() and not data["found"][26:].any(), data["found"].astype(int)
    err = np.linalg.norm(data["keypoints_raw"][:26] - rec.keypoints[order[:26]], axis=-1).mean(-1)
    assert err[6:].mean() < 1.5 * err[:6].mean() + 2, (err[:6].mean(), err[6:].mean())


class _Verifier:
    """A verifier that says the object is where the truth is: probability 1 within 20 mm, else 0."""

    def __init__(self, truth: np.ndarray):
        self.truth, self.cfg = truth, type("Cfg", (), {"threshold": 0.9})()

    def probabilities_in(self, frames, k, centres) -> np.ndarray:
        return np.array([float(np.linalg.norm(c - self.truth) < 20) for c in centres])


def test_a_verifier_vouches_for_weak_estimates_and_vetoes_confident_clutter(run: Path) -> None:
    from infer.track import Tracker

    est = PoseEstimator.load(run)
    tr = Tracker(est, Intrinsics(285.15, 285.15, 160.0, 120.0, 320, 240), None, TrackSettings(chunk=8))
    frames = np.zeros((5, 240, 320), np.uint16)
    truth = np.array([0.0, 0.0, 700.0])
    centers = np.array([truth, truth + [5, 0, 0], truth + [100, 0, 0], truth, truth + [100, 0, 0]])
    conf = np.array([0.9, 0.1, 0.1, 0.0, 0.9])
    same, none = tr.verify(frames, np.arange(5), centers, conf)
    assert (same == conf).all() and not none.any()  # no verifier: the foreground's confidence stands
    est.verifier = _Verifier(truth)
    got, verified = tr.verify(frames, np.arange(5), centers, conf)
    assert verified.tolist() == [True, True, False, True, False]
    # weak frames take the verifier's word where it is higher; a confident blob it says is not the object is vetoed
    np.testing.assert_allclose(got, [0.9, 1.0, 0.1, 1.0, 0.0])
    got, _ = tr.verify(frames, np.arange(5), centers, conf, vouch_all=True)
    np.testing.assert_allclose(got, [1.0, 1.0, 0.0, 1.0, 0.0])  # vouching for all: its word alone


class _TruthVerifier(Verifier):
    """The real verifier's choice and thresholds over a stub network: probability 1 where the cube's
    centre lies within a quarter cube of the true keypoint centroid of the frame it is given."""

    def __init__(self, rec: SyntheticRecording, cube_mm: float):
        super().__init__(VerifierConfig(cube_mm=cube_mm, threshold=0.9, threshold_agreed=0.9), None)
        self.cube = cube_mm
        self.truth = {f.tobytes(): np.where(p, kp.mean(0), np.nan) for f, kp, p in zip(rec.frames, rec.keypoints, rec.present, strict=True)}

    def probabilities_in(self, frames, k, centres) -> np.ndarray:
        truth = [self.truth.get(np.asarray(f, np.uint16).tobytes(), np.full(3, np.nan)) for f in frames]
        return np.array([float(np.linalg.norm(np.asarray(c) - t) < self.cube / 4) for c, t in zip(centres, truth, strict=True)])


def test_without_a_foreground_the_centre_is_chained_and_detection_runs_only_to_find_the_object(seq, run: Path, tmp_path: Path,
                                                                                               monkeypatch) -> None:
    """No background (as in front views): with a verifier the tracker follows the centre from frame to frame and
    detects only while the object is not found: at the start and on every 3rd frame of the absence (12-19), not in the
    23 frames in view after the first, and the network runs on a detection's frame in its chain's batch. The mouse is
    back at frame 20 and detected at 21: 20 is chained back from 21."""
    rec, folder = seq
    est = PoseEstimator.load(run)
    est.verifier = _TruthVerifier(rec, est.cube_mm)
    calls, estimates = [], []
    detect, detect_batch = est.detect, est.estimate_batch
    monkeypatch.setattr(est, "detect", lambda d, *a, **kw: calls.append(1) or detect(d, *a, **kw))
    monkeypatch.setattr(est, "estimate_batch", lambda depths, *a, **kw: estimates.append(len(depths)) or detect_batch(depths, *a, **kw))
    res = track(open_recording(folder / "recording.npy"), est, rec.intrinsics, tmp_path, "s",
                TrackSettings(chunk=32, background=False, redetect_every=3), progress=False)
    data, _ = read_session(res["h5"])
    np.testing.assert_array_equal(data["found"], rec.present)
    assert np.flatnonzero(data["source"] == 2).tolist() == [0, ABSENT[1] + 1]  # the first frame, and the return
    assert sum(calls) == 1 + len(range(ABSENT[0], ABSENT[1] + 2, 3)), calls  # frames 0, 12, 15, 18, 21
    assert not estimates  # a detection's frame is estimated in its chain's first window, not alone at batch 1
    err = np.linalg.norm(data["keypoints_raw"] - rec.keypoints, axis=-1).mean(-1)[rec.present]
    per_frame = [est.estimate(f, rec.intrinsics) for f in rec.frames[rec.present]]
    pf_err = np.mean([np.linalg.norm(e.keypoints - g, axis=-1).mean() for e, g in zip(per_frame, rec.keypoints[rec.present], strict=True)])
    assert err.mean() < 1.25 * pf_err + 1.0, (err.mean(), pf_err)


def test_a_still_object_is_kept_while_clutter_moves_elsewhere(seq, run: Path, tmp_path: Path) -> None:
    """The mouse walks for 6 frames and then sits still for 14, while a box 50 mm tall slides along the top of the view
    (the only foreground blob then): the verifier vetoes the box, and the mouse is estimated again where it sat. Without
    a verifier, the jump check does it: the box's estimate is a cube from the mouse's last one."""
    rec, _ = seq
    order = np.concatenate([np.arange(6), np.full(14, 5)])
    frames = rec.frames[order].copy()
    floor = float(np.median(frames[0][frames[0] > 0]))
    for t in range(6, 20):
        frames[t, 10:40, 20 + 12 * t : 50 + 12 * t] = floor - 50
    truth = rec.keypoints[order]
    uv = rec.intrinsics.fx * truth[..., :2] / truth[..., 2:] + [rec.intrinsics.cx, rec.intrinsics.cy]
    assert (uv[..., 1] > 60).all()  # the box never covers the mouse
    est = PoseEstimator.load(run)
    clip = SyntheticRecording(frames, truth, rec.timestamps[: len(order)], rec.intrinsics, np.ones(len(order), bool))
    path = write_stack(tmp_path / "clutter.npy", frames)

    def run_with(verifier, max_step: float = np.inf):
        est.verifier = verifier
        out = track(open_recording(path), est, rec.intrinsics, tmp_path / f"{verifier is None}{max_step}", "s",
                    TrackSettings(chunk=8, max_step=max_step), progress=False)
        data, _ = read_session(out["h5"])
        return data["found"], np.linalg.norm(data["keypoints_raw"] - truth, axis=-1).mean(-1)

    found, err = run_with(None)
    assert (err[6:] > est.cube_mm / 2).all(), err.round(1)  # the foreground alone (no jump check) follows the box
    found, err = run_with(_TruthVerifier(clip, est.cube_mm))
    assert found.all() and (err[6:] < est.cube_mm / 4).all(), (found.astype(int), err.round(1))
    found, err = run_with(None, TrackSettings().max_step)
    assert found.all() and (err[6:] < est.cube_mm / 4).all(), (found.astype(int), err.round(1))


def test_a_mouse_still_from_the_first_frame_is_found_by_detecting_the_frame_alone(seq, run: Path, tmp_path: Path) -> None:
    """The mouse sits still through all 16 frames (sensor noise only), so the recording's background holds its body and
    nothing moves: with a verifier every frame is found, as estimating each frame alone finds it (the first by the
    estimator's detection of the frame without the background, the rest at its centre, each vouched for), at the
    accuracy of per-frame estimates. Before, such a recording was never looked at: 0 of 16 (a 640x480 sequence of
    the mouse's bench: 6 of 32, per-frame 32)."""
    rec, _ = seq
    rng = np.random.default_rng(8)
    still = np.full(16, 5)
    frames = rec.frames[still].astype(np.float32) + rng.normal(0, 2, (len(still), *rec.frames.shape[1:]))
    frames = np.where(rec.frames[still] > 0, frames, 0).astype(np.uint16)
    truth = rec.keypoints[still]
    clip = SyntheticRecording(frames, truth, rec.timestamps[: len(still)], rec.intrinsics, np.ones(len(still), bool))
    est = PoseEstimator.load(run)
    est.verifier = _TruthVerifier(clip, est.cube_mm)
    out = track(open_recording(write_stack(tmp_path / "still.npy", frames)), est, rec.intrinsics, tmp_path / "out", "s",
                TrackSettings(chunk=8), progress=False)
    data, _ = read_session(out["h5"])
    assert data["found"].all(), data["found"].astype(int)
    err = np.linalg.norm(data["keypoints_raw"] - truth, axis=-1).mean(-1)
    per_frame = np.array([np.linalg.norm(est.estimate(f, rec.intrinsics).keypoints - g, axis=-1).mean()
                          for f, g in zip(frames, truth, strict=True)])
    assert err.mean() < 1.25 * per_frame.mean() + 1.0, (err.mean(), per_frame.mean())


def test_an_estimate_that_jumped_from_the_last_frame_is_estimated_again(seq, run: Path) -> None:
    """Eight frames' estimates set to the truth, but frame 5's reversed (a head-tail flip, about half a body off):
    it moved more than ``max_step`` cubes from frame 4's, so it is estimated again and the estimate nearer frame 4
    stays, as accurate as per-frame estimation; the frames that did not jump keep theirs. Before, the flip stood
    and started the next frame (the bench's mouse sequences: tracked 15.1 mm against 4.7 per frame)."""
    rec, _ = seq
    est = PoseEstimator.load(run)
    frames, truth = rec.frames[:8], rec.keypoints[:8].astype(np.float32)
    tracker = Tracker(est, rec.intrinsics, None, TrackSettings(chunk=8))
    tracker.verified, tracker.still = np.zeros(8, bool), np.zeros(8, bool)
    kps = truth.copy()
    kps[5] = truth[5][::-1]
    out = {"found": np.ones(8, bool), "source": np.ones(8, np.int8), "confidence": np.ones(8, np.float32),
           "center": kps.mean(1), "keypoints_raw": kps.copy(), "twists": np.zeros((8, 5, 6), np.float32)}
    tracker._check_jumps(frames, out)
    err = np.linalg.norm(out["keypoints_raw"] - truth, axis=-1).mean(-1)
    per_frame = np.linalg.norm(est.estimate(frames[5], rec.intrinsics).keypoints - truth[5], axis=-1).mean()
    flipped = np.linalg.norm(kps[5] - truth[5], axis=-1).mean()
    assert flipped > est.cube_mm * TrackSettings().max_step * 1.5, flipped  # the jump the check is for
    assert err[5] < 1.25 * per_frame + 1.0 and err[5] < flipped / 2, (err[5], per_frame, flipped)
    np.testing.assert_array_equal(np.delete(out["keypoints_raw"], 5, 0), np.delete(truth, 5, 0))
    crop = tracker.crop(frames[5], out["center"][5].astype(np.float64))  # its twists are its crop's, not the flip's zeros
    np.testing.assert_allclose(out["twists"][5], tracker.para_twists(crop[None])[0], atol=1e-6)
    assert np.abs(out["twists"][5]).max() > 0


def test_a_fast_steady_move_is_not_taken_for_a_jump(seq, run: Path) -> None:
    """Keypoints carried 0.3 cube a frame along x (twice ``max_step``: a fish's burst), with frame 5's reversed: the
    first step cannot be foreseen and is checked, then each frame lies where the last one's velocity takes it and
    only the flip is checked again. Checked against the last position alone, every frame was (the fish's recording
    at 8x its speed: tracked 1.04 mm without the check, 1.63 with it, 1.09 now)."""
    rec, _ = seq
    est = PoseEstimator.load(run)
    tracker = Tracker(est, rec.intrinsics, None, TrackSettings(chunk=8))
    step = np.array([0.3 * est.cube_mm, 0.0, 0.0])
    kps = (rec.keypoints[0][None] + np.arange(8)[:, None, None] * step).astype(np.float32)
    kps[5] = kps[5][::-1]
    out = {"found": np.ones(8, bool), "source": np.ones(8, np.int8), "confidence": np.ones(8, np.float32),
           "center": kps.mean(1), "keypoints_raw": kps.copy()}
    checked: list[int] = []
    tracker._recheck = lambda frames, i, refs, limit, out: checked.append(int(i)) or i != 5  # the flip stays implausible
    tracker._check_jumps(rec.frames[:8], out)
    assert checked == [1, 5], checked


def test_a_front_view_chain_follows_the_hand_not_the_forearm_behind_it() -> None:
    """A drawn front view: a hand (a disc 600 mm away) moving right 1 px a frame at the end of a forearm (a bar 5 mm
    farther, to the left edge). The nearest surface's centre of mass in the cube lies down the forearm, so a
    mean-shift chain slides along it; chaining the shift of that centre of mass stays with the hand."""
    from types import SimpleNamespace

    from infer.track import Tracker

    k = Intrinsics(500.0, 500.0, 160.0, 120.0, 320, 240)
    cfg = SimpleNamespace(gate_mm=0.0, floor_band=None, model_px=64)
    est = SimpleNamespace(cube_mm=150.0, cfg=cfg, model=None, verifier=None, recentre=1)
    v, u = np.mgrid[0:240, 0:320]
    frames, centres = [], []
    for t in range(20):
        cu = 150 + t
        d = np.zeros((240, 320), np.uint16)
        d[(np.abs(v - 120) < 12) & (u < cu)] = 605  # the forearm
        d[(u - cu) ** 2 + (v - 120) ** 2 < 20**2] = 600  # the hand
        frames.append(d)
        centres.append([(cu - k.cx) * 600 / k.fx, 0.0, 600.0])
    frames, centres = np.stack(frames), np.array(centres)
    front = Tracker(est, k, None, TrackSettings())
    shifted = np.abs(front._chain(frames[1:], centres[0], frames[0])[:, 0] - centres[1:, 0])
    meanshift = np.abs(front._chain(frames[1:], centres[0], None)[:, 0] - centres[1:, 0])
    # mm off the hand's centre after 19 frames: 9.1 chained by shifts, 20.5 by mean-shift (11.5 after the first)
    assert shifted.max() < 10 and (meanshift > 1.5 * shifted).all(), (shifted.round(1), meanshift.round(1))


def test_a_study_over_two_jobs_writes_what_each_recording_alone_writes(seq, run: Path, tmp_path: Path, capsys) -> None:
    """Two recordings and a truncated one over two worker processes: the two sessions' files are
    byte for byte those of ``infer track`` on each alone, the bad one gets its line and no files."""
    rec, folder = seq
    study = tmp_path / "study"
    study.mkdir()
    write_stack(study / "a.npy", rec.frames)
    write_stack(study / "b.npy", rec.frames[::-1].copy())
    data = (folder / "recording.mkv").read_bytes()
    (study / "cut.mkv").write_bytes(data[: len(data) // 2])
    cam = ["--intrinsics", "285.15,285.15,160,120", "--chunk", "8", "--video-frames", "0"]
    code = main(["track", str(study / "a.npy"), str(study / "b.npy"), str(study / "cut.mkv"), "--run", str(run),
                 "--out", str(tmp_path / "together"), "--jobs", "2", *cam])
    err = capsys.readouterr().err
    assert code == 1 and "cut.mkv" in err and "cut short" in err and "2 of 3 recordings" in err
    for name in ("a", "b"):
        assert main(["track", str(study / f"{name}.npy"), "--run", str(run), "--out", str(tmp_path / "alone"), *cam]) == 0
        for ext in (".h5", ".csv"):
            assert (tmp_path / "together" / f"{name}{ext}").read_bytes() == (tmp_path / "alone" / f"{name}{ext}").read_bytes()
    assert not list((tmp_path / "together").glob("cut*.h5"))


def _workers_of(pid: int) -> list[int]:
    """The study's worker processes: children of ``pid`` started by multiprocessing's spawn."""
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid \
                    and b"spawn_main" in (d / "cmdline").read_bytes():
                out.append(int(d.name))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _running(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie (an orphan's reaper may never wait for it)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="finds the workers in /proc")
def test_a_killed_study_leaves_no_worker_tracking_on(seq, run: Path, tmp_path: Path) -> None:
    """SIGKILL to ``infer track A B --jobs 2``: its workers end within seconds. Before, they went on
    tracking as orphans, then waited for work for good, writing the sessions a resumed study writes too."""
    rec, _ = seq
    for name in ("a", "b"):
        write_stack(tmp_path / f"{name}.npy", np.concatenate([rec.frames] * 30))  # 960 frames: still at work when killed
    proc = subprocess.Popen([sys.executable, "-m", "infer", "track", str(tmp_path / "a.npy"), str(tmp_path / "b.npy"), "--run", str(run),
                             "--out", str(tmp_path / "out"), "--jobs", "2", "--intrinsics", "285.15,285.15,160,120", "--chunk", "8",
                             "--video-frames", "0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers, deadline = [], time.time() + 120
    while len(workers) < 2 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
        workers = _workers_of(proc.pid)
    assert len(workers) == 2, "the study's two workers never started"
    time.sleep(3)  # at work: loading the run, tracking
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while any(_running(w) for w in workers) and time.time() < deadline:
        time.sleep(0.2)
    left = [w for w in workers if _running(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left


def test_a_study_refuses_two_recordings_with_one_session_name(run: Path, tmp_path: Path) -> None:
    from infer.study import track_study

    for d in ("s1", "s2"):
        (tmp_path / d / "depth").mkdir(parents=True)
    with pytest.raises(ValueError, match="s2/depth: its session name 'depth' is also .*s1/depth"):
        track_study([tmp_path / "s1" / "depth", tmp_path / "s2" / "depth"], run, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("passes", [1, 3, None])
def test_the_tracker_re_centres_as_often_as_its_settings_say_else_as_the_estimator(seq, run: Path, passes: int | None) -> None:
    from infer.track import Tracker

    rec, _ = seq
    est = PoseEstimator.load(run, recentre=2)  # single frames' passes: the tracker's only when its settings say None
    tr = Tracker(est, rec.intrinsics, rec.frames[ABSENT[0]].astype(np.float32), TrackSettings(chunk=8, recentre=passes))  # the empty view
    calls = {"network": 0, "estimate": 0}
    network, estimate = tr.network, tr._estimate

    def counted(name, fn):
        def call(*a, **kw):
            calls[name] += 1
            return fn(*a, **kw)
        return call

    tr.network, tr._estimate = counted("network", network), counted("estimate", estimate)
    tr.track_chunk(rec.frames[:8])
    assert calls["estimate"] > 0 and calls["network"] == calls["estimate"] * (1 + (2 if passes is None else passes)), calls


def test_the_command_line_sets_the_tracker_s_passes_and_the_session_records_them(seq, run: Path, tmp_path: Path) -> None:
    """Without --recentre the run's passes (its recentre.json: 2 here), recorded as a number."""
    import shutil

    from infer.recentring import FILE, FORMAT

    _, folder = seq
    mine = tmp_path / "run"
    shutil.copytree(run, mine)
    (mine / FILE).write_text(json.dumps({"format": FORMAT, "chosen": {"iters": 2, "pull": 1.0, "passes": 2}}))
    for passes in ("2", "3"):
        extra = [] if passes == "2" else ["--recentre", passes]  # 2: the run's
        assert main(["track", str(folder / "recording.npy"), "--run", str(mine), "--intrinsics", "285.15,285.15,160,120",
                     "--out", str(tmp_path / passes), "--video-frames", "0", *extra]) == 0
        assert json.loads(read_session(tmp_path / passes / "recording.h5")[1]["settings"])["recentre"] == int(passes)
    with pytest.raises(SystemExit):
        main(["track", str(folder / "recording.npy"), "--run", str(run), "--recentre", "4"])


def test_a_frame_whose_crop_moved_less_than_the_settle_share_leaves_the_passes(seq, run: Path) -> None:
    """The oracle is the tracker itself: settled under a whole cube, no crop moves that far, so every frame's
    first re-centring pass is its last (as with one pass); settled under 0, every pass runs; in between, more
    network rows than one pass and fewer than every pass."""
    from dataclasses import replace

    from infer.track import Tracker

    rec, _ = seq
    est = PoseEstimator.load(run)

    def passes(recentre: int, settle: float) -> tuple[np.ndarray, int]:
        est.recentring = replace(est.recentring, passes=recentre, settle=settle)
        tr = Tracker(est, rec.intrinsics, rec.frames[ABSENT[0]].astype(np.float32), TrackSettings(chunk=8, recentre=recentre))
        rows, network = [0], tr.network

        def counted(images, centers):
            rows[0] += len(images)
            return network(images, centers)

        tr.network = counted
        return tr.track_chunk(rec.frames[:8])["keypoints_raw"], rows[0]

    one, rows_one = passes(1, 0.0)
    whole, rows_whole = passes(3, 1.0)
    assert np.array_equal(whole, one, equal_nan=True) and rows_whole == rows_one
    every, rows_every = passes(3, 0.0)
    _, rows_some = passes(3, 0.02)
    assert rows_one < rows_some < rows_every, (rows_one, rows_some, rows_every)
    assert not np.array_equal(every, one, equal_nan=True)  # the passes do move these crops
