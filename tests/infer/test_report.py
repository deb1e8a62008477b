"""The report's numbers and tables against hand-computed figures (pure: no runs needed)."""

from __future__ import annotations

import numpy as np
import pytest

import skeletons
from infer.figures import curve_range
from infer.metrics import summary, swap_figures, swapped, table_keypoints
from infer.report import markdown, table


def test_summary_is_over_the_named_keypoints_only() -> None:
    dist = np.array([[1.0, 2.0, 30.0], [3.0, 4.0, 50.0]])  # (N=2, T=3) mm
    s = summary(dist, [0, 1])
    assert s["mean_mm"] == pytest.approx(2.5) and s["median_mm"] == pytest.approx(2.5) and s["worst_mm"] == pytest.approx(3.5)
    assert s["max_mm_per_frame"] == [2.0, 4.0]


def test_hand_tables_use_nyu14_first() -> None:
    name, kps = table_keypoints(skeletons.load("hand"))
    assert name == "nyu14" and len(kps) == 14
    assert table_keypoints(skeletons.load("mouse")) == ("all", [0, 1, 2, 3, 4])


def test_curve_range_follows_the_errors() -> None:
    assert curve_range({"para": np.linspace(0.5, 3.0, 100)}) == 3.0  # the fish: mm, not 0-80
    assert curve_range({"para": np.linspace(0, 37, 100), "seq": np.linspace(0, 12, 100)}) == 40.0
    assert curve_range({"para": np.full(10, 500.0)}) == 80.0


def _res(found_rate: float = 0.95) -> dict:
    ff = {"frames_with_object": 20, "found": 19, "found_rate": found_rate, "mean_mm_found": 9.0, "pipeline_fps_batch1": 40.0,
          "frames_without_object": 4, "false_positives": 1}
    sets = {"nyu14": {"mean_mm": 12.5, "median_mm": 11.0, "worst_mm": 40.0}, "all": {"mean_mm": 11.25, "median_mm": 10.0, "worst_mm": 38.0}}
    return {"object": "hand", "test_frames": 20, "preset": "fast", "num_keypoints": 23, "curve_range_mm": 40.0,
            "methods": {"seq": {"sets": sets, "full_frames": ff, "fps_batch1": 120.0, "fps_batch64": 900.0, "stages_reset": [3, 7]}}}


def test_one_keypoint_set_per_table_and_found_rate_beside_full_frame_means() -> None:
    rows = table(_res(), "nyu14")
    assert rows[0].count("network FPS") == 2 and "pipeline FPS b=1" in rows[0]
    assert rows[2] == "| deep-L2S-seq | 12.50 | 11.00 | 40.0 | 9.0 (95.0% found, 1/4 empty frames reported) | 120 | 900 | 40 |"
    res = _res()  # a split with each frame's empty view: the same figures with it as background, in the same cell
    res["methods"]["seq"]["full_frames"]["with_background"] = {**res["methods"]["seq"]["full_frames"], "found_rate": 1.0,
                                                               "mean_mm_found": 8.0, "false_positives": 0}
    assert ("| 9.0 (95.0% found, 1/4 empty frames reported); with its empty view 8.0 (100.0% found, 0/4 empty frames "
            "reported) | 120 |") in table(res, "nyu14")[2]
    md = markdown(_res(), {"nyu14": "NYU-14", "all": "all 23 keypoints"}, True)
    assert "## NYU-14" in md and "## all 23 keypoints" in md and "| deep-L2S-seq | 11.25 |" in md
    assert "2 of 23 stages reset to the identity by validation (stages 3, 7)." in md  # written before "stages": one sweep
    res = _res()
    res["methods"]["seq"]["stages"] = 69  # three sweeps over 23 keypoints (make demo's mouse said "11 of 5 stages")
    assert "2 of 69 stages reset to the identity by validation (stages 3, 7)." in markdown(res, {"nyu14": "NYU-14"}, True)
    res = _res()
    res["methods"]["seq"]["runs_on"] = "torch (ONNX Runtime differs from torch by 0.3 on the export example)"
    assert "| 120 (torch) | 900 (torch) | 40 |" in table(res, "nyu14")[2]  # FPS says what ran it


def test_swapped_frames_are_those_predicted_end_to_end_and_only_on_chains() -> None:
    """Ten of 50 mouse-like predictions read tail first (the truth reversed, plus noise) are exactly the
    frames flagged; their share of the error is the share of their errors computed by hand; a tree
    (the hand) has no end to end."""
    rng = np.random.default_rng(3)
    gt = np.cumsum(rng.normal([20.0, 0, 0], 3.0, (50, 5, 3)), 1)  # chains along x, 20 mm bones
    pred = gt + rng.normal(0, 1.0, gt.shape)
    flip = np.zeros(50, bool)
    flip[rng.choice(50, 10, replace=False)] = True
    pred[flip] = pred[flip, ::-1]
    parents = list(skeletons.load("mouse").parents)
    np.testing.assert_array_equal(swapped(pred, gt, parents), flip)
    dist = np.linalg.norm(pred - gt, axis=-1)
    sw = swap_figures(pred, gt, dist.mean(1), parents)
    assert sw["frames"] == pytest.approx(0.2) and sw["error_share"] == pytest.approx(dist[flip].mean(1).sum() / dist.mean(1).sum())
    assert swapped(pred, gt, list(skeletons.load("hand").parents)) is None
    res = _res()
    res["methods"]["seq"]["swapped"] = {"frames": 0.048, "error_share": 0.21}
    assert "| 4.8% (21% of the error) |" in table(res, "nyu14")[2]
    assert "swapped" not in table(_res(), "nyu14")[0]  # no column without a chain
