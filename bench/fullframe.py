"""python -m bench.fullframe [--objects mouse fish hand] [--size small] [--resume]   (make bench-fullframe)

Full frames and recordings as labs make them, per object: render the data (arenas, cameras, absent
frames, sequences), train para and seq (fast preset), then measure on the test_full split the found
rate, false positives and the error over found frames beside the crop error, with and without a
background; the mouse also on arena kinds it never saw in training (mazes); detection time and the
whole pipeline's FPS; and tracking through the sequences split against per-frame estimation (error,
found rate, jitter raw and smoothed), with the speed of ``infer track`` and where its time goes.
Writes results/fullframe/<object>.json and the "Full frames and tracking" section of RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bench.paper_table import Step, commit, load_done, run_step, save_step
from synth.__main__ import FULL_SHARDS

OBJECTS = ("mouse", "fish", "hand")
MAZES = ("plus_maze", "y_maze")
MAZE_FRAMES = 400  # the held-out mazes, as test_full: FULL_SHARDS shards, each camera four times
MOUSE_TRAIN_KINDS = ("open_square", "open_round", "home_cage", "operant")  # mazes held out of training
# Tried and not kept: Barnes mazes (a raised platform, synth.arenas.barnes) among detect_train's kinds, the detector and
# the verifier trained again on it (same settings and seed): the held-out mazes 119 -> 116 of 365 found (the strongest
# peak within 40 px of the mouse in 5 -> 6), detect_val through the pipeline 648 -> 633 of 706 (cost 58 -> 73),
# test_full 319 -> 321 of 359 but 0 -> 1 of 41 empty frames reported. A wide platform does not teach the detector a
# body on a narrow raised arm.
BEGIN, END = "<!-- fullframe:begin -->", "<!-- fullframe:end -->"
# the roll-in ablation belongs to the paper table, not here; one seq sweep, as RESULTS.md's tracking speeds were measured
FAST = ["seq.ablation=false", "seq.sweeps=1"]
# the pose networks' training crops hold a body partly out of view one time in ten, as detect_train and test_full do: the
# mouse's para so trained (same 4000 crops, seed 0, 6000 steps), at the true centre of test_full: every frame 11.46 -> 10.77 mm,
# partly out of view 43.63 -> 36.48, in view 7.35 -> 7.32; the crop test split (no partial views) 8.90 -> 9.19
TRAIN_SET = ["--train-set", "frames.partial=0.1"]
# full frames for the learned detector and its verifier: frames (train, val) and the synth seed
# detect_val chooses the verifier's thresholds (train.verifier.choose_thresholds) and the re-centring: at 300 / 200 / 200
# frames it held 64 / 49 / 44 without the object, and one empty frame's proposal at 0.98 set the mouse's and the hand's
# threshold near 0.99 (detect_val found 175 of 236 and 122 of 156 frames with the object), so it holds three times as many
DETECT_FRAMES = {"mouse": (6000, 900, 11), "fish": (1500, 600, 21), "hand": (1500, 600, 21)}
# More frames like detect_val for the re-centring's choice (infer.recentring), which takes both: its best rules differ
# by less than detect_val alone can tell (a pass's gain there has a standard error of 0.15-0.20 mm, the mouse, and
# 0.06-0.12, the fish: as large as the gains). Three times detect_val, rendered in 1-2 min an object.
RECENTRE_FRAMES = {"mouse": 2700, "fish": 1800, "hand": 1800}
# The mouse's detect_train grew 2000 -> 6000 frames for its verifier (the detector keeps the first 2000: detection.yaml's
# frames; trained again so, the same weights to the bit), trained 10000 steps instead of 5000, seed 1, its thresholds
# chosen on detect_val as always. The whole pipeline (seq, no background) on detect_val: found 632 -> 637 of 706,
# reported 0 -> 0 of 194, wrong objects 1 -> 0 (cost 79 -> 69; seed 0: 641, 1, 0, cost 70); test_full 313 -> 311 of 359,
# 0 -> 0 of 41, mean over found 8.38 -> 6.63 mm, wrong objects 2 -> 0 (seed 0: 315, 1 reported); the held-out mazes
# 34 -> 106 of 365, 0 of 35 (seed 0: 115). Its context crop at 1.5 cubes instead of 2.5 (2000 frames, 5000 steps):
# detect_val 621 found, 1 reported (cost 90), the held-out mazes 77, 1 reported: not kept. The fish's verifier from 4500
# detect_train frames (not 1500) at 5000 steps (not 2000): detect_val 455 -> 455 of 476, 0 of 124, wrong 2 -> 1 (cost 31 ->
# 26), but test_full 327 -> 322 of 348 and still 1 of 52 reported: not kept, on one frame's evidence.
# The test_full figures in these comments are the earlier test_full's: 100 frames in 2 shards, so 2 cameras (86-90 with
# the object). Tried and not kept: the mouse's verifier mined from 8000 detect_train frames instead of 2000 (same detector,
# steps and width; two seeds each): on 400 mixed-camera frames found 325, 324 against 323, 328 of 356, reported 2, 1
# against 2, 2 of 44 empty frames; detect_val 192, 191 against 192, 194 of 232.
# Tried and not kept: each detector trained 10000 steps on more frames (detect_train2: mouse 2000, fish 1500, hand
# 3000). The hand's found 90.9 -> 95.5% of test_full, but its recording's tracked frames 99.1 -> 97.8%; the mouse's and
# the fish's were no better (within a frame on test_full; the fish's mean 4.38 -> 4.82 mm on 400 more frames).
# the verifier's training: the mouse's wider and longer (on detect_val: 199 of 227 found against 194 with
# 2000 steps at width 16, 0 of 73 reported in empty frames with either)
# The hand's verifier is two networks from two seeds, their probabilities averaged (train.verifier.VerifierConfig.members):
# the single networks' likeliest empty frames differ (the mouse's detect_val: 0.958 and 0.999 alone, 0.844 for the pair).
# Through the whole pipeline (seq, no background, the same detector and pose runs, thresholds chosen on detect_val's
# proposals as always), one network -> the pair, found and empty frames reported on detect_val; test_full:
# - the hand 436 -> 451 of 489, 1 -> 1 of 111; 331 -> 345 of 370, 0 -> 0 of 30;
# - the mouse 639 -> 644 of 706, 0 -> 2 of 194; 313 -> 322 of 359, 0 -> 1 of 41;
# - the fish 455 -> 461 of 476, 0 -> 1 of 124; 327 -> 328 of 348, 1 -> 1 of 52.
# The mouse's and the fish's pairs only moved along the trade of found against reported, so they keep one network. The
# mouse's two detect_val reports are rescues (PoseEstimator.rescued; without rescues the pair found 631 and reported 0):
# re-centred on the pose network's estimate, empty frames' candidates scored up to 0.9956 by the pair, 0.944 by one network.
# Tried and not kept, the mouse (detect_val's proposals: found of 706, 0 of 194 reported): a third network (test_full 322
# found, 1 reported); crops at 48 pixels instead of 32 (561 against 565); positives labelled by the distance to training's
# crop centre as well as to the true centroid (619 against 636, every proposal kept); the pair trained with void=0.5
# (test_full 311 found, 0 reported; the held-out mazes 100 of 365 against the pair's 67, at a threshold of 0.996 that one
# of 800 empty frames rendered apart came within 0.002 of)
# The verifier settings above (the mouse 5000 steps at width 24, the fish 2000, the hand 2000 as a pair) and the
# detector settings below are each object's section of train/detection.yaml, which make detection trains with too.
# the fish's detector predicts the centre's depth (train.detector.DetectorConfig.depth_head): on the same data and pose runs,
# test_full found 84 -> 82 of 87, reported in empty frames 1 -> 0 of 13, wrong objects 3 -> 0, mean over found 6.17 -> 3.41 mm;
# detect_val 147 -> 145 of 151, 2 -> 0 of 49; the sequences 116 -> 117 of 118 without a background, 116 -> 112 with it.
# The hand's was worse (test_full 77 -> 67 of 90), the mouse's mixed (test_full 76 -> 77 of 86, detect_val 205 -> 208 of 232,
# the sequences 83 -> 74 of 93, the held-out mazes 26 -> 28 of 87): not used there. The mouse's again on today's data, as
# its pair (members=2 depth_head=true, its verifier trained on its proposals as detection.yaml says; seq, no background,
# through the whole pipeline): detect_val found 632 -> 620 of 706, reported 0 -> 1 of 194, mean 7.49 -> 6.88 mm; test_full
# 313 -> 310 of 359, 0 -> 0 of 41, mean over found 8.38 -> 6.21 mm, wrong objects 2 -> 0; the sequences 117 -> 117 of
# 117; the held-out mazes 34 -> 96 of 365 (mean 11.43 -> 10.97). Fewer frames found on both in-distribution splits, and the
# verifier's threshold at any of 0.96-0.99 reported an empty detect_val frame: not used, though it generalises better.
# The mouse's detector is two networks trained alike, averaged (train.detector.DetectorConfig.members): behind one verifier,
# two single trainings found 71 and 76 of test_full's 86 frames with the object, the pair 79 (the sequences 84, 90 -> 87 of
# 93; the held-out mazes 20, 20 -> 20 of 87; 0 empty frames reported by any). The fish's pair was no better (82, 83 -> 82 of
# 87; the sequences 118, 116 -> 117 of 118), nor the hand's (78, 76 -> 77 of 90, and 1 of 10 empty frames reported against 0;
# the sequences 97 of 97 by all three), so they keep one network.
# where RESULTS.md's runs come from (data, pose runs, detector, verifier)
VERIFIER_RUNS = ("Every object's data, pose runs, detector and verifier were made from nothing again for these figures, one object "
                 "at a time (`--no-measure`, on a machine that had none of them; each training step's last line is the earlier "
                 "invocation's to the digit), each run's second look then chosen (`--resume`); the mouse and the fish were measured "
                 "in one invocation, the hand in the next (each step's commit and time are in `results/fullframe/steps.json`).")
# single-frame detection compared: (detector, verifier) as PoseEstimator.load takes them
DETECTIONS = {"geometric": ("geometric", None), "verified": ("auto", "auto")}
# a recording as a lab makes one, for tracking and its speed: one arena and camera, 20 s at 30 fps of smooth
# motion; (camera, chance of a stretch without the object): the mouse and the fish cannot leave their arena and
# tank, the hand leaves the RealSense's view for a while
RECORDING_FRAMES = 600
RECORDINGS = {"mouse": ("primesense", 0.0), "fish": (None, 0.0), "hand": ("realsense-d435-640x480", 1.0)}
TIMING_REPEATS = 3  # each frame's pipeline time: the median of this many runs (one pass's FPS moved by 25-50% run to run)
DETECTION_LABELS = {"geometric": "geometric", "verified": "proposals + verifier"}


def plan(obj: str, size: str, data: Path, runs: Path, workers: int, seq_steps: int, para_steps: int | None = None) -> list[Step]:
    """The user's commands: synth (mouse: mazes held out, plus a maze-only test split), train para, seq."""
    kinds = [f"arena.kinds=[{','.join(MOUSE_TRAIN_KINDS)}]"] if obj == "mouse" else []
    steps = [Step(f"{obj}: synth", ["-m", "synth", "all", "--object", obj, "--size", size, "--root", str(data),
                                    "--workers", str(workers), "--quiet", *TRAIN_SET, *kinds])]
    if obj == "mouse":
        steps.append(Step("mouse: synth held-out mazes", ["-m", "synth", "--object", "mouse", "--split", "test_full_mazes",
                                                          "--n", str(MAZE_FRAMES), "--out", str(data / "mouse" / "test_full_mazes"),
                                                          "--workers", str(workers), "--quiet", "full_frame=true",
                                                          f"shard_size={-(-MAZE_FRAMES // FULL_SHARDS)}",
                                                          "frames.absent=0.1", "frames.background=true",
                                                          f"arena.kinds=[{','.join(MAZES)}]"]))
    where = [f"data={data}", f"runs={runs}"]
    steps += [Step(f"{obj}: train {m}", ["-m", "train", "--object", obj, "--method", m, "--preset", "fast", "--quiet", *where,
                                         *FAST, *([f"seq.steps={seq_steps}"] if m == "seq" else []),
                                         *([f"steps={para_steps}"] if para_steps else [])]) for m in ("para", "seq")]
    return steps + detection_steps(obj, data, runs, workers, kinds) + [recording_step(obj, data, kinds)]


def recording_step(obj: str, data: Path, kinds: list[str]) -> Step:
    """One continuous recording (:data:`RECORDINGS`): a single shard, so a single render process."""
    camera, absent = RECORDINGS[obj]
    return Step(f"{obj}: synth recording", ["-m", "synth", "--object", obj, "--split", "recording", "--n", str(RECORDING_FRAMES),
                                            "--out", str(data / obj / "recording"), "--workers", "1", "--quiet", "--seed", "7",
                                            f"sequence.frames={RECORDING_FRAMES}", f"shard_size={RECORDING_FRAMES}",
                                            f"sequence.absent={absent}", *([f"frames.cameras=[{camera}]"] if camera else []), *kinds])


def detection_steps(obj: str, data: Path, runs: Path, workers: int, kinds: list[str]) -> list[Step]:
    """Full frames for detection (20% without the object, 10% partly out of view), the learned centre
    detector trained on them, the verifier of its proposals for the object's para run, then each pose
    run's re-centring (:mod:`infer.recentring`) and its second look at refused frames (:mod:`infer.provisional`)
    chosen on detect_val and recentre_val."""
    n_train, n_val, seed = DETECT_FRAMES[obj]
    splits = (("detect_train", n_train), ("detect_val", n_val), ("recentre_val", RECENTRE_FRAMES[obj]))
    steps = [Step(f"{obj}: synth {split}", ["-m", "synth", "--object", obj, "--split", split, "--n", str(n), "--out", str(data / obj / split),
                                            "--workers", str(workers), "--quiet", "--seed", str(seed + i), "full_frame=true",
                                            "frames.absent=0.2", "frames.partial=0.1", "shard_size=50", *kinds])
             for i, (split, n) in enumerate(splits)]
    steps.append(Step(f"{obj}: train detector", ["-m", "train.detector", "--object", obj, "--data", str(data), "--runs", str(runs),
                                                 "--steps", "6000", "--quiet"]))
    steps.append(Step(f"{obj}: train verifier", ["-m", "train.verifier", "--run", str(runs / obj / "para-fast"), "--detector",
                                                 str(runs / obj / "detector-fast"), "--data", str(data), "--quiet"]))
    steps += [Step(f"{obj}: choose {m}'s re-centring", ["-m", "infer", "recentre", "--run", str(runs / obj / f"{m}-fast"), "--split",
                                                         str(data / obj / "detect_val"), str(data / obj / "recentre_val")])
              for m in ("para", "seq")]
    steps += [Step(f"{obj}: choose {m}'s second look", ["-m", "infer", "provisional", "--run", str(runs / obj / f"{m}-fast"), "--split",
                                                         str(data / obj / "detect_val"), str(data / obj / "recentre_val")])
              for m in ("para", "seq")]
    return steps


def crop_error(run: Path, test_dir: Path) -> dict[str, Any]:
    """Mean error (mm) of a run on the test split's crops, over the report's keypoint set."""
    from infer import metrics
    from infer.estimator import PoseEstimator
    from synth.shards import Split
    from train.data import prepare

    est = PoseEstimator.load(run)
    split = Split(test_dir)
    gt = split.batch(np.arange(len(split)), keys=("keypoints",))["keypoints"].astype(np.float64)
    name, kps = metrics.table_keypoints(est.skel)
    crop = metrics.evaluate_crops(est, prepare(test_dir, est.skel, est.cfg), gt, est.cfg.method)
    return {"set": name, "keypoints": kps, **{k: v for k, v in metrics.summary(crop.dist, kps).items() if k != "max_mm_per_frame"}}


def full_frame_figures(run: Path, folder: Path, keypoints: list[int], modes: tuple[str, ...], crops: Path) -> dict[str, Any]:
    """Per detection (:data:`DETECTIONS`) infer.fullframe_eval's figures without the per-frame records, each
    beside the same network at the true centre of the frames it found (:func:`infer.fullframe_eval.at_true_centre`),
    and the pose network alone at batch 1 on the ``crops`` split's prepared crops, timed right after the pipeline."""
    from infer.estimator import PoseEstimator
    from infer.fullframe_eval import at_true_centre, evaluate_full_frames, true_centre_errors
    from infer.metrics import network_fps
    from train.data import prepare

    out: dict[str, Any] = {}
    true_centre, prepared = None, None
    for name, (detector, verifier) in DETECTIONS.items():
        est = PoseEstimator.load(run, detector=detector, verifier=verifier)
        if name != "geometric" and est.verifier is None:
            continue  # no verifier run beside the pose run
        if true_centre is None:  # cropped at the true centre, detection plays no part
            true_centre, prepared = true_centre_errors(est, folder, keypoints), prepare(crops, est.skel, est.cfg)
        res = evaluate_full_frames(est, folder, modes=modes, keypoints=keypoints, timing_repeats=TIMING_REPEATS)
        net = network_fps(est, prepared, 1)
        out[name] = {m: {**{k: v for k, v in res[m].items() if k != "per_frame"}, **at_true_centre(res[m]["per_frame"], true_centre),
                         "network_fps_batch1": net} for m in modes} | {"frames": res["frames"]}
    return out


def detection_times(run: Path, folders: list[Path], per_size: int = 15) -> dict[str, dict[str, float]]:
    """Per detection (:data:`DETECTIONS`) and frame size the median milliseconds of
    :meth:`PoseEstimator.detect` on up to ``per_size`` frames of that size from ``folders`` (after a
    warm-up on each)."""
    from infer.estimator import PoseEstimator, check_depth
    from infer.fullframe_eval import frame_intrinsics, frame_sizes
    from synth.shards import Split

    by_size: dict[str, list[tuple[Split, int]]] = {}
    for folder in folders:
        split = Split(folder)
        idx = list(range(len(split)))
        for i, (w, h) in zip(idx, frame_sizes(split, idx), strict=True):
            by_size.setdefault(f"{w}x{h}", []).append((split, i))
    frames = {size: [(check_depth(sp[i]["full"]), frame_intrinsics(sp, sp[i])) for sp, i in members[:per_size]]
              for size, members in sorted(by_size.items())}  # read once, timed per detection
    out: dict[str, dict[str, float]] = {}
    for name, (detector, verifier) in DETECTIONS.items():
        est = PoseEstimator.load(run, detector=detector, verifier=verifier)
        if name != "geometric" and est.verifier is None:
            continue
        out[name] = {}
        for size, some in frames.items():
            for d, k in some:  # traced graphs' first calls
                est.detect(d, k)
            ms = []
            for d, k in some:
                t0 = time.perf_counter()
                est.detect(d, k)
                ms.append(1000 * (time.perf_counter() - t0))
            out[name][size] = float(np.median(ms))
    return out


def sequences(split_dir: Path) -> list[dict[str, np.ndarray]]:
    """The sequences split as recordings: frames (n, H, W), truth (n, T, 3) mm (NaN: absent), intrinsics."""
    from synth.shards import Split

    split = Split(split_dir)
    ids = split.batch(np.arange(len(split)), keys=("sequence",))["sequence"]
    out = []
    for sid in np.unique(ids):
        idx = np.flatnonzero(ids == sid)
        frames = [split[int(i)] for i in idx]  # one shard each, but shards differ in frame size: no split.batch
        b = {k: np.stack([f[k] for f in frames]) for k in ("full", "keypoints", "present", "frame_intrinsics")}
        out.append({"frames": b["full"], "truth": b["keypoints"].astype(np.float64), "present": b["present"].astype(bool),
                    "intrinsics": b["frame_intrinsics"][0]})
    return out


def tracking(run: Path, split_dir: Path, keypoints: list[int], repeat: int = 20, settings: Any = None,
             detection: str = "verified") -> dict[str, Any]:
    """Tracked (infer.track) against per-frame estimation on every sequence: error over found frames,
    found rate and jitter (mean acceleration error) raw, Savitzky-Golay and One-Euro; then the speed of
    tracking one sequence repeated ``repeat`` times from a .npy, decoding and writing included.
    ``detection``: a key of :data:`DETECTIONS` (the estimator's re-detection and verifier)."""
    from infer.detect import build_background
    from infer.estimator import PoseEstimator
    from infer.readers import open_recording
    from infer.readers.stack import write_stack
    from infer.session import read_session
    from infer.smoothing import jitter
    from infer.track import TrackSettings, track
    from synth.camera import Intrinsics

    detector, verifier = DETECTIONS[detection]
    est = PoseEstimator.load(run, detector=detector, verifier=verifier)
    seqs = sequences(split_dir)
    acc: dict[str, list] = {k: [] for k in ("tracked_raw", "tracked_savgol", "tracked_one_euro", "per_frame")}
    found: dict[str, list] = {"tracked": [], "per_frame": []}
    truths, presents = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for j, s in enumerate(seqs):
            k = Intrinsics.from_array(s["intrinsics"])
            path = write_stack(Path(tmp) / f"seq{j}.npy", s["frames"])
            track(open_recording(path), est, k, Path(tmp) / "out", f"seq{j}", settings or TrackSettings(), progress=False)
            data, _ = read_session(Path(tmp) / "out" / f"seq{j}.h5")
            bg = build_background(s["frames"])
            per = np.full_like(s["truth"], np.nan)
            for i, frame in enumerate(s["frames"]):
                e = est.estimate(frame, k, background=bg)
                if e.found:
                    per[i] = e.keypoints
            for key, arr in (("tracked_raw", data["keypoints_raw"]), ("tracked_savgol", data["keypoints"]),
                             ("tracked_one_euro", data["keypoints_one_euro"]), ("per_frame", per)):
                arr = np.where(data["found"][:, None, None], arr, np.nan) if key.startswith("tracked") else arr
                acc[key].append(arr[:, keypoints])
            found["tracked"].append(data["found"].astype(bool))
            found["per_frame"].append(np.isfinite(per[:, 0, 0]))
            truths.append(s["truth"][:, keypoints])
            presents.append(s["present"])
        speed = track_speed(est, seqs, repeat, Path(tmp)) if repeat else None
    return {"sequences": len(seqs), "frames": int(sum(len(p) for p in presents)),
            "frames_with_object": int(sum(p.sum() for p in presents)),
            **{key: _track_figures(acc[key], found["tracked" if key.startswith("tracked") else "per_frame"], truths, presents, jitter)
               for key in acc}, "speed": speed}


def _track_figures(tracks, founds, truths, presents, jitter) -> dict[str, Any]:
    errs = np.concatenate([np.linalg.norm(t - g, axis=-1).mean(-1)[f & p] for t, g, f, p in zip(tracks, truths, founds, presents, strict=True)])
    with_obj = sum(int(p.sum()) for p in presents)
    hits = sum(int((f & p).sum()) for f, p in zip(founds, presents, strict=True))
    false = sum(int((f & ~p).sum()) for f, p in zip(founds, presents, strict=True))
    jit = [jitter(t, g) for t, g in zip(tracks, truths, strict=True)]
    jit = [x for x in jit if np.isfinite(x)]
    return {"found_rate": hits / max(with_obj, 1), "false_positives": false, "mean_mm_found": float(errs.mean()) if len(errs) else None,
            "jitter_mm_per_frame2": float(np.mean(jit)) if jit else None}


def track_speed(est, seqs: list[dict[str, np.ndarray]], repeat: int, tmp: Path, repeats: int = 3) -> dict[str, Any]:
    """``infer track``'s frames/s on the 640x480 (else the first) sequence repeated ``repeat`` times,
    read from a .npy: decode, detection, crops, network, confidence and writes (no MP4), per stage;
    the first run and the median of ``repeats`` more (this VM's speed drifts between runs)."""
    from infer.readers import open_recording
    from infer.readers.stack import write_stack
    from infer.track import TrackSettings, track
    from synth.camera import Intrinsics

    s = next((q for q in seqs if q["frames"].shape[1:] == (480, 640)), seqs[0])
    frames = np.concatenate([s["frames"]] * repeat)
    path = write_stack(tmp / "speed.npy", frames)
    k = Intrinsics.from_array(s["intrinsics"])
    runs = []
    for run in range(1 + repeats):  # after the first: traced graphs, page cache and this VM's memory warm, as in a long session
        t0 = time.perf_counter()
        res = track(open_recording(path), est, k, tmp / f"speed-{run}", "speed", TrackSettings(), progress=False)
        runs.append((time.perf_counter() - t0, res["seconds"]))
    seconds, stages = sorted(runs[1:], key=lambda r: r[0])[repeats // 2]  # the median of the warm runs
    return {"frames": len(frames), "size": f"{frames.shape[2]}x{frames.shape[1]}", "fps": len(frames) / seconds,
            "fps_first_run": len(frames) / runs[0][0], "warm_runs": repeats, "present": float(s["present"].mean()),
            "seconds_per_stage": stages, "study": study_speed(est.run, path, k, tmp)}


def study_speed(run: Path, path: Path, k: Any, tmp: Path, copies: int = 8, jobs: int = 2) -> dict[str, Any]:
    """``infer track``'s frames/s over a study: ``copies`` of the recording at ``path`` over ``jobs``
    processes (:mod:`infer.study`), wall clock with the processes' start-up and the summary plots (no
    MP4), right after :func:`track_speed`'s single-recording runs."""
    from infer.study import track_study

    links = []
    for i in range(copies):
        links.append(tmp / f"study-{i}{path.suffix}")
        links[-1].unlink(missing_ok=True)
        links[-1].symlink_to(path)
    res = track_study(links, run, tmp / "study", jobs, intrinsics=f"{k.fx},{k.fy},{k.cx},{k.cy}", video_frames=0, progress=False)
    if res.errors:
        raise RuntimeError(f"study speed: {next(iter(res.errors.values()))}")
    return {"recordings": copies, "jobs": jobs, "frames": res.frames, "fps": res.frames / res.wall_s, "startup_s": res.startup_s,
            "warm_fps": res.warm_fps}


def measure(obj: str, data: Path, runs: Path) -> dict[str, Any]:
    """Every figure of one object (runs trained by :func:`plan`)."""
    from infer import recentring
    from infer.fullframe_eval import background_modes

    root = data / obj
    res: dict[str, Any] = {"object": obj}
    for method in ("para", "seq"):
        run = runs / obj / f"{method}-fast"
        crop = crop_error(run, root / "test")
        test_full = root / "test_full"
        entry = {"crop": crop, "full_frames": full_frame_figures(run, test_full, crop["keypoints"], background_modes(test_full), root / "test"),
                 # single frames of recordings: without, and with the recording's own background (its median)
                 "sequence_frames": full_frame_figures(run, root / "sequences", crop["keypoints"], ("none", "sequence"), root / "test")}
        if method == "para":  # detection does not depend on the pose network
            entry["detect_ms"] = detection_times(run, [root / "test_full", root / "sequences"])
        if obj == "mouse":
            mazes = root / "test_full_mazes"
            entry["held_out_mazes"] = full_frame_figures(run, mazes, crop["keypoints"], background_modes(mazes), root / "test")
        if method == "seq":
            entry["tracking"] = tracking(run, root / "sequences", crop["keypoints"])
            if (runs / obj / "verifier-fast").is_dir():  # the same without the learned detection, for comparison
                entry["tracking_geometric"] = tracking(run, root / "sequences", crop["keypoints"], repeat=0, detection="geometric")
            if (root / "recording").is_dir():
                entry["recording"] = tracking(run, root / "recording", crop["keypoints"], repeat=1)
        own, rough, vouched = recentring.read_rules(run)  # the rules its re-centring passes used (infer.recentring)
        entry["recentring"] = own.label
        if vouched:  # and the one from starts no verifier vouched for (geometric detections)
            entry["recentring_rough"] = rough.label
        entry["second_look"] = second_look_label(run)
        res[method] = entry
    return res


def second_look_label(run: Path) -> str | None:
    """The run's second look at refused frames (:mod:`infer.provisional`) as RESULTS.md names it; None without a choice."""
    from infer import provisional

    if not (run / provisional.FILE).is_file():
        return None
    pair = provisional.read(run)
    return "none" if pair is None else f"{pair.threshold:.2f} and a fit of {pair.min_fit:g}"


def second_look_sentence(all_res: dict[str, dict[str, Any]]) -> str:
    """Each object's second look (threshold and least fit), as RESULTS.md says it; '' where no run has one."""
    looks = {obj: {m: r[m].get("second_look") for m in ("para", "seq") if m in r} for obj, r in all_res.items()}
    if not any(v for r in looks.values() for v in r.values()):
        return ""
    return ("Without a background, a frame whose candidates the verifier all refused gets a second look (`infer.provisional`): "
            "its likeliest candidate stands if the verifier gave it a second, lower threshold and the pose estimate there "
            "explains the cube's points (`infer.confidence`) at least so well, both chosen per pose run on `detect_val` and "
            f"`recentre_val`, least cost (`infer provisional`; none: no frame taken): {per_object(looks)}. ")


def per_object(values: dict[str, dict[str, Any]]) -> str:
    """Each object's value per method, once where its methods agree: "mouse a; fish para b, seq c"."""
    return "; ".join(f"{obj} " + (str(next(iter(r.values()))) if len(set(r.values())) == 1 else ", ".join(f"{m} {v}" for m, v in r.items()))
                     for obj, r in values.items())


def recentring_sentence(all_res: dict[str, dict[str, Any]]) -> str:
    """Which re-centring rule each object's runs used, as RESULTS.md says it."""
    from infer.recentring import TRAINING

    def label(entry: dict[str, Any]) -> str | None:
        rough = entry.get("recentring_rough")
        return entry.get("recentring") if rough is None else f"{entry.get('recentring')} (rough starts: {rough})"

    rules = {obj: {m: label(r[m]) for m in ("para", "seq") if m in r} for obj, r in all_res.items()}
    if not any(v for r in rules.values() for v in r.values()):
        return ""
    return ("The re-centring passes crop by each pose run's rule, chosen with their number on `detect_val` and `recentre_val` "
            "(three times as many frames like it; `infer recentre`, `infer.recentring`: more passes only where they lower the "
            f"mean by 1% and by more than its standard error; training's is {TRAINING.label}), and where the verifier's "
            "detections chose it, a rule "
            f"for rough starts, chosen over those starts, the same a third of a cube off and the geometric detector's own, "
            f"which geometric detections take: {per_object(rules)}. ")


def _f(x: float | None, nd: int = 2) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def _ff_cells(ff: dict[str, Any], crop_mm: float) -> str:
    ratio = None if ff.get("mean_mm_found") is None else ff["mean_mm_found"] / crop_mm
    found = f"{100 * ff['found_rate']:.1f}% ({ff['found']}/{ff['frames_with_object']})"
    return (f"{found} | {_status_cell(ff)} | {_camera_cell(ff)} | {ff['false_positives']}/{ff['frames_without_object']} | "
            f"{_f(ff.get('mean_mm_found'))} | {_f(ratio)} | {_f(ff.get('true_centre_mm_found'))} | "
            f"{_f(ff.get('pipeline_fps_batch1'), 0)} | {_f(ff.get('network_fps_batch1'), 0)}")


STATUS_LABELS = (("ok", "in view"), ("touching", "touching"), ("partial", "partly out of view"))  # touching: a wall, the desk


def _status_cell(ff: dict[str, Any]) -> str:
    """Found of frames per status (in view, touching a wall or the hand's desk, partly out of view) and, where
    recorded, the mean over those found; - where not recorded."""
    by, means = ff.get("by_status"), ff.get("mean_mm_found_by_status", {})
    if not by:
        return "-"
    return ", ".join(f"{label} {by[s][0]}/{by[s][1]}" + (f" ({means[s]:.1f} mm)" if s in means else "")
                     for s, label in STATUS_LABELS if s in by)


def _tallies(by: dict[str, list[int]], means: dict[str, float] | None = None) -> str:
    """Per key of ``summarise``'s [found, with object, reported, empty] tallies: "key found/with (reported/empty)",
    and the mean over found, where recorded: "key found/with, x.x mm (reported/empty)"."""
    means = means or {}
    return ", ".join(f"{key} {f}/{n}" + (f", {means[key]:.1f} mm" if key in means else "") + (f" ({fp}/{e})" if e else "")
                     for key, (f, n, fp, e) in sorted(by.items()))


def _camera_cell(ff: dict[str, Any]) -> str:
    """Per frame size: found of the frames with the object (and the mean over found, where recorded), and reported
    of those without; - where not recorded."""
    by = ff.get("by_camera")
    return _tallies(by, ff.get("mean_mm_found_by_camera")) if by else "-"


def arena_table(all_res: dict[str, dict[str, Any]]) -> list[str]:
    """Per object and single-frame split, seq's proposals + verifier without a background, found of the frames with the
    object and reported of those without, per arena kind."""
    lines = ["| object | split | per arena kind: found of frames with the object, mean over found (reported of empty frames) |",
             "|---|---|---|"]
    for obj, res in all_res.items():
        for key, name in (("full_frames", "test_full"), ("held_out_mazes", "held-out mazes")):
            ff = res.get("seq", {}).get(key, {}).get("verified", {}).get("none", {})
            if ff.get("by_arena"):
                lines.append(f"| {obj} | {name} | {_tallies(ff['by_arena'], ff.get('mean_mm_found_by_arena'))} |")
    return lines


def visible_table(all_res: dict[str, dict[str, Any]]) -> list[str]:
    """Per object, test_full through seq's proposals + verifier, without and with the empty view: found of the frames
    with the object and the mean over found, by how much of the body the scene lets the camera see
    (:data:`infer.fullframe_eval.VISIBLE_BINS`); no rows for figures measured before synth recorded it."""
    from infer.fullframe_eval import VISIBLE_BINS

    lines = ["| object | background | " + " | ".join(f"{label} of the body in view" for _, _, label in VISIBLE_BINS) + " |",
             "|---|---|" + "---|" * len(VISIBLE_BINS)]
    for obj, res in all_res.items():
        verified = res.get("seq", {}).get("full_frames", {}).get("verified", {})
        for mode, name in (("none", "none"), ("sample", "its empty view")):
            ff = verified.get(mode, {})
            by, means = ff.get("by_visible"), ff.get("mean_mm_found_by_visible", {})
            if by:
                cells = [(f"{by[label][0]}/{by[label][1]}" + (f", {means[label]:.1f} mm" if label in means else "")) if label in by
                         else "-" for _, _, label in VISIBLE_BINS]
                lines.append(f"| {obj} | {name} | " + " | ".join(cells) + " |")
    return lines


def full_frame_table(all_res: dict[str, dict[str, Any]], key: str) -> list[str]:
    """One row per object, method and background: found rate, false positives, mean over found frames
    beside the crop mean, their ratio (target <= 1.15 for seq) and the pipeline's FPS at batch 1."""
    lines = ["| object | method | crop mean (mm) | detection | background | found (of frames with the object) | "
             "found by status (mean over found) | found by camera, mean over found (reported of empty) | reported in empty frames | "
             "mean over found (mm) | / crop mean | the same frames at the true centre (mm) | pipeline FPS b=1 | "
             "its pose network alone b=1 (FPS) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for obj, res in all_res.items():
        for method in ("para", "seq"):
            entry = res.get(method, {})
            if key not in entry:
                continue
            crop = entry["crop"]["mean_mm"]
            for det, figures in entry[key].items():
                for mode, label in (("none", "none"), ("sample", "its empty view"), ("sequence", "the recording's median")):
                    if mode in figures:
                        lines.append(f"| {obj} | {method} | {crop:.2f} | {DETECTION_LABELS[det]} | {label} | "
                                     f"{_ff_cells(figures[mode], crop)} |")
    return lines


def tracking_table(all_res: dict[str, dict[str, Any]], keys: tuple[str, ...] = ("tracking_geometric", "tracking")) -> list[str]:
    """Per object, tracked (raw and smoothed) against per-frame estimation, from the seq entries ``keys``."""
    lines = ["| object | frames (with object) | detection | estimate | found | reported while absent | mean over found (mm) | "
             "jitter (mm/frame^2) |", "|---|---|---|---|---|---|---|---|"]
    names = {"per_frame": "per frame (detect every frame)", "tracked_raw": "tracked, raw", "tracked_savgol": "tracked, Savitzky-Golay",
             "tracked_one_euro": "tracked, One-Euro (causal)"}
    for obj, res in all_res.items():
        seq = res.get("seq", {})
        for key in keys:
            t = seq.get(key)
            if not t:
                continue
            det = "geometric" if key == "tracking_geometric" or "tracking_geometric" not in seq else "verified"
            for name, label in names.items():
                r = t[name]
                lines.append(f"| {obj} | {t['frames']} ({t['frames_with_object']}) | {DETECTION_LABELS[det]} | {label} | "
                             f"{100 * r['found_rate']:.1f}% | {r['false_positives']} | {_f(r['mean_mm_found'])} | "
                             f"{_f(r['jitter_mm_per_frame2'])} |")
    return lines


def detection_time_table(all_res: dict[str, dict[str, Any]]) -> list[str]:
    """Median ms of single-frame detection per object, detection and frame size (test_full's cameras)."""
    sizes = sorted({size for res in all_res.values() for t in res.get("para", {}).get("detect_ms", {}).values() for size in t},
                   key=lambda x: [int(v) for v in x.split("x")])
    lines = ["| object | detection | " + " | ".join(sizes) + " |", "|---|---|" + "---|" * len(sizes)]
    for obj, res in all_res.items():
        for det, t in res.get("para", {}).get("detect_ms", {}).items():
            lines.append(f"| {obj} | {DETECTION_LABELS[det]} | " + " | ".join(_f(t.get(sz), 1) for sz in sizes) + " |")
    return lines


def speed_table(all_res: dict[str, dict[str, Any]]) -> list[str]:
    lines = ["| object | recording | frames (object in view) | size | infer track FPS (decode to written session) | first run (FPS) "
             "| its network alone, same run (FPS) | a study of 8 copies over 2 jobs, same run (FPS) | where the time goes (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for obj, res in all_res.items():
        for key, label in (("tracking", "a 32-frame sequence repeated"), ("recording", "one continuous recording")):
            t = res.get("seq", {}).get(key)
            if not t or not t.get("speed"):
                continue
            sp = t["speed"]
            stages = ", ".join(f"{k} {v:.2f}" for k, v in sorted(sp["seconds_per_stage"].items(), key=lambda kv: -kv[1]))
            net = sp["seconds_per_stage"].get("network")
            net_fps = "-" if not net else f"{sp['frames'] / net:.0f}"
            first = f"{sp['fps_first_run']:.0f}" if "fps_first_run" in sp else "-"
            view = f" ({sp['present']:.0%})" if "present" in sp else ""
            st = sp.get("study")
            study = "-" if not st else f"{st['warm_fps']:.0f} ({st['fps']:.0f} all in)"
            lines.append(f"| {obj} | {label} | {sp['frames']}{view} | {sp['size']} | {sp['fps']:.0f} | {first} | {net_fps} | {study} "
                         f"| {stages} |")
    return lines


def seq_start_table(seq_start: dict[str, dict[str, Any]]) -> list[str]:
    """bench.seq_start's figures: mean (median) mm per object, data set and where seq starts."""
    from bench.seq_start import VARIANTS

    names = {"para": "para alone", "seq_from_para": "seq from para (the tracker's)",
             "seq_from_previous": "seq from the previous frame's seq estimate", "seq_chained": "seq from its own last result, chained"}
    lines = ["| object | frames | " + " | ".join(names[v] for v in VARIANTS) + " |", "|---|---|" + "---|" * len(VARIANTS)]
    for obj, sets in seq_start.items():
        for name, r in sets.items():
            cells = " | ".join(f"{r[v]['mean_mm']:.2f} ({r[v]['median_mm']:.2f})" for v in VARIANTS)
            lines.append(f"| {obj} | {name} ({r['para']['frames']}) | {cells} |")
    return lines


def markdown(all_res: dict[str, dict[str, Any]], seq_start: dict[str, dict[str, Any]] | None = None) -> str:
    any_res = next(iter(all_res.values()))
    again = [f"{what} of the {obj} measured again {r[key]}, on the same runs and data." for key, what in
             (("tracking_measured", "Tracking (its two tables)"), ("timing_measured", "Detection times"))
             for obj, r in all_res.items() if r.get(key)]
    when = {(r.get("measured"), str(r.get("commit"))[:10]) for r in all_res.values()}
    measured = (f"measured {any_res.get('measured')} at commit `{str(any_res.get('commit'))[:10]}`" if len(when) == 1 else
                "measured " + "; ".join(f"{o} {r.get('measured')} at `{str(r.get('commit'))[:10]}`" for o, r in all_res.items()))
    lines = [BEGIN, "## Full frames and tracking", "",
             f"Made by `make bench-fullframe` (`python -m bench.fullframe`), {measured}, on this machine's 2 cores. "
             "Data: `synth all --size small` per object (arenas, "
             "cameras, 10% empty frames, 10% partly out of view in test_full, an edge of the frame cutting their keypoints; test_full "
             "is 400 frames in 16 shards, each shard one camera in turn: the mouse's and the hand's four (the sidecar's, Kinect v2, "
             "RealSense 848x480 and 1280x720) 100 frames each, the fish's one; the sequences one camera each; no body "
             "through a wall: a draw whose trunk crosses one is drawn again; the mouse trained without mazes), para and seq of the "
             "fast preset without the roll-in ablation (para 6000 steps, seq 1000 per stage), trained on crops 10% partly out of "
             "view (`--train-set frames.partial=0.1`: the crop test split has none). "
             "Detection: *geometric* is `infer.detect` alone; *proposals + verifier* "
             "is `infer.verify`: the learned centre detector (`train.detector`, 6000 steps on the `detect_train` full frames, 20% "
             "without the object) proposes its 5 strongest peaks, judged strongest first by the verifier (`train.verifier`, "
             "2000 steps on proposals mined from the same frames, the mouse's 10000 at width 24 from its 6000 detect_train "
             "frames, of which its detector saw the first 2000, its probability averaged over the cube's four flips; "
             "thresholds chosen on `detect_val`); where the detector has no "
             "depth head, a refused peak is judged again at a second centre, the near surface of a wider window under it, "
             "taken only where the verifier's probability is half-way from its threshold to 1; "
             "only when it vouches for none does the geometric blob join them, and it picks one; when it vouches for none of them, "
             "its likeliest is cropped again around the pose network's estimate there and judged once more, or it says absent "
             "(`PoseEstimator.rescued`). On single frames a seq run's first pass (and the rescue's estimate) is its para "
             "alone; the tracker runs the whole network, with the run's passes (`TrackSettings.recentre`). "
             f"{recentring_sentence(all_res)}{second_look_sentence(all_res)}"
             f"The networks run through ONNX Runtime (`infer.runtime`). {VERIFIER_RUNS} "
             "Errors over the report's keypoint set (NYU-14 for the hand). A mean over found frames always stands beside the found "
             "rate, and *found by status* splits the frames with the object into those wholly in view, touching (a wall; the hand: "
             "the desk or a held object) and partly out of view; pipeline FPS is the whole of `PoseEstimator.estimate` at batch 1 "
             f"(detection, crops, network, re-centring, confidence), each frame's time the median of {TIMING_REPEATS} runs of it, "
             "beside *its pose network alone* at batch 1 on the test split's prepared crops, timed right after the pipeline (the "
             "pipeline runs the detector's and the verifier's networks and one pose pass per re-centring too); "
             "this machine's speed drifts by 25-50% between passes, so compare FPS across commits only where they were measured "
             "in one run. *The same frames at the true centre*: the same pose run on the frames that row found, cropped at each "
             "one's true keypoint centroid instead of the detection (refined and re-centred as a detection is): against the mean "
             "over found it is what detection itself costs, and against the crop mean what the frames themselves cost (walls, "
             "an edge of the view).", *([""] + [" ".join(again)] if again else []), "",
             "### Full frames through detection (test_full: a new arena and camera pose per frame)", "",
             *full_frame_table(all_res, "full_frames"), "",
             "### Frames of recordings, one at a time, without and with the recording's background (sequences split)", "",
             *full_frame_table(all_res, "sequence_frames"), "",
             "### An arena kind held out of training (the mouse on plus and Y mazes)", "", *full_frame_table(all_res, "held_out_mazes"), "",
             "### Found per arena kind (seq, proposals + verifier, no background)", "", *arena_table(all_res), "",
             "### Found by how much of the body is in view (test_full, seq, proposals + verifier)", "",
             "The body's pixels in the frame over its pixels with nothing else drawn (synth's `object_px` / `object_px_alone`; the "
             "part out of the frame counts in neither): a mouse under a home cage's food hopper or wire lid, or behind an "
             "operant chamber's equipment, is partly hidden. Each cell: found of the frames with the object, mean over found.", "",
             *visible_table(all_res), "",
             "### Single-frame detection time (median ms per frame, the cameras of test_full and the sequences, no background)", "",
             *detection_time_table(all_res), "",
             "### Tracking the sequences split against per-frame estimation (seq)", "", *tracking_table(all_res), "",
             f"### Tracking one continuous recording ({RECORDING_FRAMES} frames, 20 s at 30 fps: one arena and camera)", "",
             "`synth --split recording` (`bench.fullframe.RECORDINGS`): the mouse in an arena at 640x480 (PrimeSense), the fish in "
             "its tank (1024x1024), the hand before a RealSense at 640x480, out of view for one stretch.", "",
             *tracking_table(all_res, ("recording",)), "",
             "### Speed of `infer track` (seq, from .npy)", "",
             "The median of three more runs of the same recording in the same process: a long session's steady speed. The first run adds "
             "its one-off set-up (ONNX export of each network) and, on this VM, the first touch of memory pages; both columns include "
             "the background, decoding and the writes. The object is out of view for the share of frames not in brackets, "
             "where the tracker looks for it on every 4th frame (its detection, 10-40 ms a frame). The repeated sequence jumps "
             "at each repeat (a new start, lost and found again); the continuous recording moves as a real one does. A study "
             "(`infer track A B ... --jobs 2`, :mod:`infer.study`) tracks its recordings side by side, one process and core each: "
             "its column is frames/s over 8 copies of the same recording once each job is warm (its recordings after its first, "
             "summed over the 2 jobs: a long study's rate; each session's summary plot included), and in brackets the wall clock "
             "of the whole study with the processes' start-up (spawn, torch, loading the run and exporting its networks: "
             "once per job, however long the study).", "",
             *speed_table(all_res), "",
             *(["### Where seq starts (`python -m bench.seq_start`: crops at the true centre, frames with the object)", "",
                "Mean (median) mm over the report's keypoints. Starting from the previous frame's pose (moved into this frame's "
                "crop) does not help, and chained frame after frame it drifts away: the stages learned to correct para's "
                "errors, not their own.", "", *seq_start_table(seq_start), ""] if seq_start else []), END]
    return "\n".join(lines)


def update_results(path: Path, section: str) -> None:
    """Put ``section`` between the markers of RESULTS.md (appended the first time)."""
    text = path.read_text() if path.is_file() else ""
    if BEGIN in text and END in text:
        text = text[: text.index(BEGIN)] + section + text[text.index(END) + len(END):]
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    path.write_text(text)


def write_section(results: Path, out: Path) -> None:
    """RESULTS.md's section from the per-object figures in ``results`` (and bench.seq_start's, if there)."""
    all_res = {o: json.loads((results / f"{o}.json").read_text()) for o in OBJECTS if (results / f"{o}.json").is_file()}
    start = results / "seq_start.json"
    if all_res:
        update_results(out, markdown(all_res, json.loads(start.read_text()) if start.is_file() else None))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.fullframe", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS)
    ap.add_argument("--size", default="small")
    ap.add_argument("--data", type=Path, default=Path("data-fullframe"))
    ap.add_argument("--runs", type=Path, default=Path("runs-fullframe"))
    ap.add_argument("--results", type=Path, default=Path("results/fullframe"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("RESULTS.md"))
    ap.add_argument("--seq-steps", type=int, default=1000, help="steps per seq stage (the fast preset's 2000-2500 cost 12 min on the hand)")
    ap.add_argument("--para-steps", type=int, help="para's training steps (default: the fast preset's 6000)")
    ap.add_argument("--resume", action="store_true", help="reuse finished steps (results/fullframe/steps.json)")
    ap.add_argument("--measure-only", action="store_true", help="only the measurements, on runs already trained")
    ap.add_argument("--tracking-only", action="store_true", help="measure tracking again, keep the other figures of results/fullframe")
    ap.add_argument("--timing-only", action="store_true", help="measure detection times again, keep the other figures")
    ap.add_argument("--no-measure", action="store_true",
                    help="make the data and runs only (two invocations on different objects side by side, then --measure-only alone)")
    args = ap.parse_args(argv)
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    started, sha = time.strftime("%Y-%m-%d %H:%M %Z"), commit()
    done = load_done(args.results)  # the record of every step run; reused only with --resume
    for obj in args.objects:
        steps = plan(obj, args.size, args.data, args.runs, args.workers, args.seq_steps, args.para_steps)
        if args.measure_only or args.timing_only:
            steps = []
        elif args.tracking_only:  # the recording is tracking's data
            steps = [s for s in steps if s.name.endswith("synth recording") and not (args.data / obj / "recording").is_dir()]
        for step in steps:
            old = done.get(step.name) if args.resume else None
            if old is not None and old.argv == step.argv:
                print(f"== {step.name}: done by the invocation of {old.started} ({old.seconds:.0f} s)", flush=True)
                continue
            step.commit, step.started = sha, started
            run_step(step, env)
            done[step.name] = step
            save_step(args.results, step)
        t0 = time.perf_counter()
        if args.no_measure:
            continue
        if args.timing_only:
            res = json.loads((args.results / f"{obj}.json").read_text())
            res["para"]["detect_ms"] = detection_times(args.runs / obj / "para-fast", [args.data / obj / d for d in ("test_full", "sequences")])
            res["timing_measured"] = f"{started} at {sha[:10]}"
            (args.results / f"{obj}.json").write_text(json.dumps(res, indent=1))
            continue
        if args.tracking_only:
            res = json.loads((args.results / f"{obj}.json").read_text())
            run, kps = args.runs / obj / "seq-fast", res["seq"]["crop"]["keypoints"]
            res["seq"]["tracking"] = tracking(run, args.data / obj / "sequences", kps)
            if "tracking_geometric" in res["seq"]:  # the same table's rows without the learned detection
                res["seq"]["tracking_geometric"] = tracking(run, args.data / obj / "sequences", kps, repeat=0, detection="geometric")
            if (args.data / obj / "recording").is_dir():
                res["seq"]["recording"] = tracking(run, args.data / obj / "recording", kps, repeat=1)
            res["tracking_measured"] = f"{started} at {sha[:10]}"
            (args.results / f"{obj}.json").write_text(json.dumps(res, indent=1))
            continue
        res = measure(obj, args.data, args.runs)
        res.update(measured=started, commit=sha, measure_seconds=time.perf_counter() - t0,
                   steps={s.name: s.seconds for s in done.values() if s.name.startswith(f"{obj}:")})
        args.results.mkdir(parents=True, exist_ok=True)
        (args.results / f"{obj}.json").write_text(json.dumps(res, indent=1))
        print(json.dumps(res, indent=1)[:3000], flush=True)
    if args.no_measure:
        return 0
    write_section(args.results, args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
