"""Detection measured on a full-frame split: found rate over frames with the object, false positives
over frames without, the error over found frames beside them, and the whole pipeline's FPS at batch 1,
with and without a background.

A split's samples have "full" (H, W) uint16 mm and "keypoints" (T, 3) mm; optionally "present"
(absent-object frames: 0), "background" (H, W) mm (the same view without the object) or a
"sequence" id (frames of one recording: their median is the background), and per-frame intrinsics
in "frame_intrinsics" (fx, fy, cx, cy, width, height); else the manifest's camera.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from infer.detect import Detection, build_background
from infer.estimator import Estimate, PoseEstimator
from synth.arenas import KINDS, STATUS_NAME
from synth.camera import Intrinsics
from synth.shards import Split

MODES = ("none", "sample", "sequence")  # where a background comes from
MIN_EMPTY = 3  # a sequence's frames without the object make its background when it has this many
# how much of the body the scene lets the camera see: its pixels in view over its pixels drawn alone (synth's
# object_px / object_px_alone; the part out of the frame counts in neither), in these bins
VISIBLE_BINS = ((0.0, 0.5, "under half"), (0.5, 0.9, "half to 90%"), (0.9, float("inf"), "90% or more"))


def background_modes(folder: str | Path) -> tuple[str, ...]:
    """The background modes a split can be measured in: none, and its frames' own empty views ("sample")
    where it stores them (synth's ``frames.background``)."""
    return ("none", "sample") if "background" in Split(Path(folder)).keys else ("none",)


def frame_intrinsics(split: Split, sample: dict[str, np.ndarray]) -> Intrinsics:
    """The sample's own full-frame intrinsics, else the manifest's camera."""
    if "frame_intrinsics" in sample:
        return Intrinsics.from_array(sample["frame_intrinsics"])
    cam = split.manifest["settings"]["camera"]
    return Intrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])


def frame_sizes(split: Split, idx: list[int]) -> list[tuple[int, int]]:
    """(width, height) of each sample's full frame, from its intrinsics: no frame is read."""
    if "frame_intrinsics" not in split.keys:
        cam = split.manifest["settings"]["camera"]
        return [(int(cam["width"]), int(cam["height"]))] * len(idx)
    return [(int(round(a[4])), int(round(a[5]))) for a in split.batch(idx, keys=("frame_intrinsics",))["frame_intrinsics"]]


def backgrounds(split: Split, idx: list[int], mode: str) -> dict[int, np.ndarray | None]:
    """Per frame its background: none; the sample's own ("sample"); or the median of its sequence's
    frames ("sequence"): of those without the object when there are :data:`MIN_EMPTY`, else all."""
    if mode == "none":
        return {i: None for i in idx}
    if mode == "sample":
        return {i: split[i]["background"].astype(np.float32) for i in idx}
    if mode != "sequence":
        raise ValueError(f"background mode {mode!r}: expected one of {MODES}")
    groups: dict[int, list[int]] = defaultdict(list)
    for i in idx:
        groups[int(split[i]["sequence"])].append(i)
    out = {}
    for members in groups.values():
        empty = [i for i in members if "present" in split[i] and not split[i]["present"]]
        use = empty if len(empty) >= MIN_EMPTY else members  # a short sequence's median holds a mouse that sat still
        bg = build_background(np.stack([split[i]["full"] for i in use]))
        out.update({i: bg for i in members})
    return out


def visible_bin(share: float | None) -> str | None:
    """The :data:`VISIBLE_BINS` label of a body's visible share (None: not recorded)."""
    if share is None:
        return None
    return next(label for lo, hi, label in VISIBLE_BINS if lo <= share < hi)


def summarise(records: list[dict[str, Any]], cube_mm: float, min_confidence: float) -> dict[str, Any]:
    """Found rate, false positives, errors over found frames (never one without the others)."""
    with_obj = [r for r in records if r["present"]]
    without = [r for r in records if not r["present"]]
    reported = [r["found"] and r["confidence"] >= min_confidence for r in records]
    found = [r for r, rep in zip(records, reported, strict=True) if rep and r["present"]]
    errs = np.array([r["error_mm"] for r in found])
    by_status: dict[str, list[int]] = {}  # status -> [found, frames]: where the misses are
    by_camera: dict[str, list[int]] = {}  # frame size -> [found, frames with the object, reported, frames without]
    by_arena: dict[str, list[int]] = {}  # arena kind -> the same
    by_visible: dict[str, list[int]] = {}  # visible share bin -> [found, frames]: are the misses hidden bodies?
    errors: dict[str, dict[str, list[float]]] = {"status": {}, "camera": {}, "arena": {}, "visible": {}}  # over found, per key
    for r, rep in zip(records, reported, strict=True):
        for by, key in ((by_camera, r.get("camera", "?")), (by_arena, r.get("arena", "?"))):
            tally = by.setdefault(key, [0, 0, 0, 0])
            tally[0 if r["present"] else 2] += rep
            tally[1 if r["present"] else 3] += 1
        if r["present"]:
            seen = visible_bin(r.get("visible"))
            for by, key in ((by_status, r.get("status", "ok")), (by_visible, seen)):
                if key is not None:
                    tally = by.setdefault(key, [0, 0])
                    tally[0] += rep
                    tally[1] += 1
            if rep:
                for what, key in (("status", r.get("status", "ok")), ("camera", r.get("camera", "?")),
                                  ("arena", r.get("arena", "?")), ("visible", seen)):
                    if key is not None:
                        errors[what].setdefault(key, []).append(r["error_mm"])
    means = {what: {k: float(np.mean(v)) for k, v in by.items()} for what, by in errors.items()}
    false_positives = sum(rep for r, rep in zip(records, reported, strict=True) if not r["present"])
    return {
        "frames_with_object": len(with_obj), "found": len(found), "found_rate": len(found) / max(len(with_obj), 1),
        "mean_mm_found": float(errs.mean()) if len(errs) else None,
        "median_mm_found": float(np.median(errs)) if len(errs) else None,
        "wrong_object": int(sum(r["centre_error_mm"] > cube_mm / 2 for r in found)),  # found, but the crop missed it
        "frames_without_object": len(without),
        "false_positives": int(false_positives),
        "min_confidence": min_confidence,
        "by_status": by_status,
        "mean_mm_found_by_status": means["status"],
        "by_camera": by_camera,
        "mean_mm_found_by_camera": means["camera"],
        "by_arena": by_arena,
        "mean_mm_found_by_arena": means["arena"],
        "by_visible": by_visible,
        "mean_mm_found_by_visible": means["visible"],
        "pipeline_fps_batch1": len(records) / max(sum(r["seconds"] for r in records), 1e-9),
        "pipeline_ms_median": 1000 * float(np.median([r["seconds"] for r in records])) if records else None,
    }


def visible_share(s: dict[str, np.ndarray]) -> float | None:
    """The share of a sample's body (in the frame) that the scene lets the camera see; None where synth did not
    record it (data made before object_px_alone) or the body drew no pixel."""
    alone = int(s.get("object_px_alone", 0))
    return float(s["object_px"]) / alone if alone > 0 and "object_px" in s else None


def _record(est: PoseEstimator, s: dict[str, np.ndarray], k: Intrinsics, bg: np.ndarray | None, keypoints: list[int],
            repeats: int = 1) -> dict[str, Any]:
    times = []
    for _ in range(repeats):  # the same estimate each time: only its time is measured again
        t0 = time.perf_counter()
        e: Estimate = est.estimate(s["full"], k, background=bg)
        times.append(time.perf_counter() - t0)
    seconds = float(np.median(times))
    present = bool(s["present"]) if "present" in s else True
    rec = {"present": present, "found": e.found, "confidence": e.confidence, "seconds": seconds, "reason": e.reason,
           "error_mm": None, "centre_error_mm": None, "status": STATUS_NAME.get(int(s.get("status", 0)), "ok"),
           "camera": f"{k.width}x{k.height}", "arena": KINDS[int(s["arena"])] if int(s.get("arena", 255)) < len(KINDS) else "none",
           "visible": visible_share(s)}
    if e.found and present:
        truth = s["keypoints"][keypoints]
        rec["error_mm"] = float(np.linalg.norm(e.keypoints[keypoints] - truth, axis=-1).mean())
        rec["centre_error_mm"] = float(np.linalg.norm(e.keypoints.mean(0) - s["keypoints"].mean(0)))
    return rec


def evaluate_full_frames(est: PoseEstimator, folder: str | Path, modes: tuple[str, ...] = ("none",),
                         limit: int | None = None, keypoints: list[int] | None = None,
                         min_confidence: float = 0.0, warmup: int = 2, timing_repeats: int = 1) -> dict[str, Any]:
    """Per background mode (see :data:`MODES`) the :func:`summarise` figures of ``est`` on the first
    ``limit`` frames of the split at ``folder``; errors over ``keypoints`` (default all); an FPS
    is the whole of :meth:`PoseEstimator.estimate` at batch 1 (detection, crops, network, re-centring,
    confidence), not counting building backgrounds, each frame's time the median of ``timing_repeats``
    runs of it (this machine's speed drifts within a pass). ``per_frame`` keeps each frame's record."""
    split = Split(Path(folder))
    idx = list(range(min(limit or len(split), len(split))))
    kp = list(range(len(est.skel.keypoints))) if keypoints is None else list(keypoints)
    out: dict[str, Any] = {"folder": str(folder), "frames": len(idx)}
    for mode in modes:
        bgs = backgrounds(split, idx, mode)
        first: dict[tuple[int, int], int] = {}  # the first frame of each size: traced graphs' first calls are slow
        for i, size in zip(idx, frame_sizes(split, idx), strict=True):
            first.setdefault(size, i)
        for i in first.values():
            for _ in range(warmup):
                est.estimate(split[i]["full"], frame_intrinsics(split, split[i]), background=bgs[i])
        records = []
        for i in idx:
            s = split[i]
            records.append(_record(est, s, frame_intrinsics(split, s), bgs[i], kp, timing_repeats))
        out[mode] = {**summarise(records, est.cube_mm, min_confidence), "per_frame": records}
    return out


def true_centre_errors(est: PoseEstimator, folder: str | Path, keypoints: list[int] | None = None,
                       limit: int | None = None) -> list[float | None]:
    """Per frame of the split the mean keypoint error (mm) of ``est`` cropped at the true keypoint
    centroid instead of detecting (refined and re-centred as any detection is: training's crops), None
    for frames without the object: what the same network does on the same frames given the right centre."""
    split = Split(Path(folder))
    kp = list(range(len(est.skel.keypoints))) if keypoints is None else list(keypoints)
    out: list[float | None] = []
    for i in range(min(limit or len(split), len(split))):
        s = split[i]
        if "present" in s and not s["present"]:
            out.append(None)
            continue
        truth = np.asarray(s["keypoints"], np.float64)
        e = est.estimate(s["full"], frame_intrinsics(split, s), at=truth.mean(0))
        out.append(float(np.linalg.norm(e.keypoints[kp] - truth[kp], axis=-1).mean()))
    return out


def at_true_centre(records: list[dict[str, Any]], errors: list[float | None], min_confidence: float = 0.0) -> dict[str, Any]:
    """:func:`true_centre_errors` beside a pass's per-frame ``records``: their mean over the frames the
    pass reported (so detection's own cost is the pass's mean over found against this) and over every
    frame with the object."""
    if len(errors) != len(records):
        raise ValueError(f"at_true_centre: {len(records)} records but {len(errors)} errors")
    found = [e for r, e in zip(records, errors, strict=True) if r["present"] and r["found"] and r["confidence"] >= min_confidence]
    every = [e for r, e in zip(records, errors, strict=True) if r["present"]]
    return {"true_centre_mm_found": float(np.mean(found)) if found else None,
            "true_centre_mm": float(np.mean(every)) if every else None}


Detector = Callable[[np.ndarray, Intrinsics, np.ndarray | None], Detection]  # (frame mm, intrinsics, background) -> Detection
Refiner = Callable[[np.ndarray, Intrinsics, np.ndarray], np.ndarray]  # (frame mm, intrinsics, centre) -> centre


def _detection_record(detect: Detector, s: dict[str, np.ndarray], k: Intrinsics, bg: np.ndarray | None,
                      refine: Refiner | None) -> dict[str, Any]:
    d = s["full"].astype(np.float32)  # as the estimator's check_depth hands frames on
    t0 = time.perf_counter()
    det = detect(d, k, bg)
    seconds = time.perf_counter() - t0
    present = bool(s["present"]) if "present" in s else True
    rec = {"present": present, "found": det.found, "score": det.score, "seconds": seconds, "size": f"{k.width}x{k.height}",
           "reason": det.reason, "centre_error_mm": None, "refined_error_mm": None}
    if det.found and present:
        truth = s["keypoints"].astype(np.float64).mean(0)
        rec["centre_error_mm"] = float(np.linalg.norm(det.center - truth))
        if refine is not None:
            rec["refined_error_mm"] = float(np.linalg.norm(refine(d, k, det.center) - truth))
    return rec


def summarise_detection(records: list[dict[str, Any]], cube_mm: float) -> dict[str, Any]:
    """Found rate (and found with the centre inside the cube's half-width: the crop holds the object),
    false positives, centre errors over found frames (raw and after the estimator's refinement), and
    detection ms per frame size (detection alone: from a float32 frame to a Detection)."""
    with_obj = [r for r in records if r["present"]]
    found = [r for r in with_obj if r["found"]]
    key = "refined_error_mm" if found and found[0]["refined_error_mm"] is not None else "centre_error_mm"
    right = [r for r in found if r[key] < cube_mm / 2]
    errs = np.array([r[key] for r in found])
    raw = np.array([r["centre_error_mm"] for r in found])
    sizes = sorted({r["size"] for r in records})
    return {
        "frames_with_object": len(with_obj), "found": len(found), "found_rate": len(found) / max(len(with_obj), 1),
        "found_right": len(right), "found_right_rate": len(right) / max(len(with_obj), 1),
        "frames_without_object": len(records) - len(with_obj),
        "false_positives": int(sum(r["found"] for r in records if not r["present"])),
        "centre_mm_mean_found": float(raw.mean()) if len(raw) else None,
        "refined_mm_mean_found": float(errs.mean()) if len(errs) and key == "refined_error_mm" else None,
        "refined_mm_median_found": float(np.median(errs)) if len(errs) and key == "refined_error_mm" else None,
        "detect_ms_median": {sz: 1000 * float(np.median([r["seconds"] for r in records if r["size"] == sz])) for sz in sizes},
        "frames_per_size": {sz: sum(r["size"] == sz for r in records) for sz in sizes},
    }


def evaluate_detection(detect: Detector, folder: str | Path, cube_mm: float, modes: tuple[str, ...] = ("none",),
                       limit: int | None = None, refine: Refiner | None = None, warmup: int = 2) -> dict[str, Any]:
    """Detection alone (no pose run needed) on a full-frame split, per background mode: the
    :func:`summarise_detection` figures of ``detect(frame (H, W) float32 mm, intrinsics, background or
    None) -> Detection``; ``refine(frame, intrinsics, centre) -> centre`` is the estimator's first
    re-centring (what its crop is cut around), measured beside the raw centre."""
    split = Split(Path(folder))
    idx = list(range(min(limit or len(split), len(split))))
    out: dict[str, Any] = {"folder": str(folder), "frames": len(idx)}
    for mode in modes:
        bgs = backgrounds(split, idx, mode)
        s0 = split[idx[0]]
        for _ in range(warmup):
            detect(s0["full"].astype(np.float32), frame_intrinsics(split, s0), bgs[idx[0]])
        records = [_detection_record(detect, split[i], frame_intrinsics(split, split[i]), bgs[i], refine) for i in idx]
        out[mode] = {**summarise_detection(records, cube_mm), "per_frame": records}
    return out
