"""Full-frame figures: the found rate split by the frames' status, counted by hand; a frame's time, the median of its runs."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bench.fullframe import _camera_cell, _status_cell
from infer.estimator import Estimate
from infer.fullframe_eval import _record, at_true_centre, summarise, true_centre_errors
from synth.arenas import KINDS
from synth.camera import Intrinsics


def _rec(status: str, found: bool, present: bool = True, conf: float = 1.0, camera: str = "640x480", err: float = 5.0) -> dict:
    return {"present": present, "found": found, "confidence": conf, "seconds": 0.01, "status": status, "camera": camera,
            "error_mm": err if found and present else None, "centre_error_mm": 4.0 if found and present else None}


def test_found_by_status_counts_the_frames_with_the_object_of_each_status() -> None:
    recs = [_rec("ok", True), _rec("ok", True), _rec("ok", False), _rec("touching", True), _rec("touching", False),
            _rec("partial", False), _rec("absent", True, present=False), _rec("ok", True, conf=0.2)]
    s = summarise(recs, 150.0, min_confidence=0.5)  # the last is found with too little confidence: a miss
    assert s["by_status"] == {"ok": [2, 4], "touching": [1, 2], "partial": [0, 1]}
    assert s["found"] == 3 and s["frames_with_object"] == 7 and s["false_positives"] == 1
    assert _status_cell(s) == "in view 2/4 (5.0 mm), touching 1/2 (5.0 mm), partly out of view 0/1"
    assert _status_cell({"found": 1}) == "-"  # figures measured before statuses were recorded


def test_found_by_camera_and_mean_by_status_are_counted_per_frame_size() -> None:
    recs = [_rec("ok", True, err=2.0), _rec("ok", True, camera="512x424", err=10.0), _rec("touching", True, camera="512x424", err=30.0),
            _rec("ok", False, camera="512x424"), _rec("absent", True, present=False, camera="512x424"),
            _rec("absent", False, present=False)]
    s = summarise(recs, 150.0, min_confidence=0.0)
    assert s["by_camera"] == {"640x480": [1, 1, 0, 1], "512x424": [2, 3, 1, 1]}
    assert s["by_arena"] == {"?": [3, 4, 1, 2]}  # records without an arena
    assert s["mean_mm_found_by_status"] == {"ok": 6.0, "touching": 30.0}
    assert s["mean_mm_found_by_camera"] == {"640x480": 2.0, "512x424": 20.0}  # (10 + 30) / 2; the empty frame's report is no error
    assert s["mean_mm_found_by_arena"] == {"?": 14.0}
    assert _camera_cell(s) == "512x424 2/3, 20.0 mm (1/1), 640x480 1/1, 2.0 mm (0/1)"
    assert _camera_cell({k: v for k, v in s.items() if k != "mean_mm_found_by_camera"}) == "512x424 2/3 (1/1), 640x480 1/1 (0/1)"


def test_found_by_visible_share_bins_the_frames_by_the_body_in_view() -> None:
    from bench.fullframe import visible_table
    from infer.fullframe_eval import visible_share

    recs = [{**_rec("ok", True, err=2.0), "visible": 1.0}, {**_rec("ok", False), "visible": 0.2},
            {**_rec("touching", True, err=6.0), "visible": 0.5}, {**_rec("ok", True, err=4.0), "visible": 0.49},
            {**_rec("absent", False, present=False), "visible": None}, _rec("ok", True)]  # the last: not recorded
    s = summarise(recs, 150.0, min_confidence=0.0)
    assert s["by_visible"] == {"90% or more": [1, 1], "under half": [1, 2], "half to 90%": [1, 1]}
    assert s["mean_mm_found_by_visible"] == {"90% or more": 2.0, "half to 90%": 6.0, "under half": 4.0}
    rows = visible_table({"mouse": {"seq": {"full_frames": {"verified": {"none": s}}}}})
    assert rows[2] == "| mouse | none | 1/2, 4.0 mm | 1/1, 6.0 mm | 1/1, 2.0 mm |" and len(visible_table({"fish": {}})) == 2
    assert visible_share({"object_px": np.int32(30), "object_px_alone": np.int32(40)}) == 0.75
    assert visible_share({"object_px": np.int32(0), "object_px_alone": np.int32(0)}) is None  # absent
    assert visible_share({"object_px": np.int32(30)}) is None  # data made before object_px_alone


class _SlowFirst:
    """An estimator whose first call on a frame takes 40 ms (the machine busy) and later ones 1 ms."""

    def __init__(self):
        self.calls = 0

    def estimate(self, depth, k, background=None):
        self.calls += 1
        time.sleep(0.04 if self.calls == 1 else 0.001)
        return Estimate(None, reason="none here")


def test_a_frames_time_is_the_median_of_its_runs() -> None:
    sample = {"full": np.zeros((4, 4), np.uint16), "keypoints": np.zeros((2, 3)), "present": np.array(0)}
    est = _SlowFirst()
    k = Intrinsics(2.0, 2.0, 1.5, 1.5, 4, 4)
    once = _record(est, sample, k, None, [0, 1])
    thrice = _record(_SlowFirst(), sample, k, None, [0, 1], repeats=3)
    assert est.calls == 1 and once["seconds"] >= 0.04 and once["camera"] == "4x4" and once["arena"] == "none"
    assert _record(est, {**sample, "arena": np.uint8(KINDS.index("home_cage"))}, k, None, [0, 1])["arena"] == "home_cage"
    assert thrice["seconds"] < 0.02 and not thrice["found"] and not thrice["present"]


def test_the_arena_table_lists_each_kind_of_a_split() -> None:
    from bench.fullframe import arena_table

    by = {"home_cage": [7, 9, 1, 2], "open_square": [10, 10, 0, 0]}
    res = {"mouse": {"seq": {"full_frames": {"verified": {"none": {"by_arena": by}}}}}}
    assert arena_table(res)[2] == "| mouse | test_full | home_cage 7/9 (1/2), open_square 10/10 |"
    res["mouse"]["seq"]["full_frames"]["verified"]["none"]["mean_mm_found_by_arena"] = {"home_cage": 14.77, "open_square": 5.85}
    assert arena_table(res)[2] == "| mouse | test_full | home_cage 7/9, 14.8 mm (1/2), open_square 10/10, 5.8 mm |"
    assert len(arena_table({"fish": {"seq": {}}})) == 2  # figures measured before arenas were recorded: no rows


def test_the_true_centre_figures_pair_each_frame_with_the_frames_the_pass_reported() -> None:
    recs = [_rec("ok", True), _rec("ok", False), _rec("touching", True), _rec("ok", True, conf=0.2), _rec("absent", True, present=False)]
    got = at_true_centre(recs, [2.0, 8.0, 4.0, 16.0, None], min_confidence=0.5)
    assert got == {"true_centre_mm_found": 3.0, "true_centre_mm": 7.5}  # found: frames 0 and 2; with the object: 0-3
    with pytest.raises(ValueError, match="5 records but 4 errors"):
        at_true_centre(recs, [2.0, 8.0, 4.0, 16.0])


class _Offset:
    """An estimator that knows each frame's truth and puts every keypoint 3, 4, 0 mm off it, moved by as much
    as the centre it is told to crop at is off the true keypoint centroid: 5 mm exactly when told that centroid."""

    def __init__(self, split):
        self.truth = {split[i]["full"].tobytes(): np.asarray(split[i]["keypoints"], np.float64) for i in range(len(split))}
        self.skel = SimpleNamespace(keypoints=list(range(len(next(iter(self.truth.values()))))))

    def estimate(self, depth, k, background=None, at=None):
        t = self.truth[depth.tobytes()]
        return Estimate(t + np.array([3.0, 4.0, 0.0]) + (np.asarray(at) - t.mean(0)))


def test_true_centre_errors_crop_each_frame_with_the_object_at_its_keypoint_centroid(tiny_data: Path) -> None:
    from synth.shards import Split

    folder = tiny_data / "mouse" / "test_full"
    split = Split(folder)
    errs = true_centre_errors(_Offset(split), folder)
    present = ["present" not in split[i] or bool(split[i]["present"]) for i in range(len(split))]
    assert len(errs) == len(split) and any(present)
    assert all((e == pytest.approx(5.0)) if p else e is None for e, p in zip(errs, present, strict=True))
