"""RESULTS.md's target check: ratios and verdicts against hand-computed figures, one keypoint set per table."""

from __future__ import annotations

from pathlib import Path

from bench.paper_table import PAPER, object_section, twists_section


def _method(mean: float, fps1: float = 100.0) -> dict:
    full = {"frames_with_object": 10, "found": 9, "found_rate": 0.9, "mean_mm_found": mean + 2, "pipeline_fps_batch1": 30.0}
    return {"sets": {"all": {"mean_mm": mean, "median_mm": mean * 0.8}, "nyu14": {"mean_mm": mean + 1.0, "median_mm": mean}},
            "fps_batch1": fps1, "fps_batch64": 10 * fps1, "full_frames": full}


def test_targets_are_checked_against_the_measured_figures() -> None:
    res = {"test_frames": 1000, "table_set": "all", "methods": {"baseline": _method(6.0), "para": _method(5.0),
                                                                "seq": _method(4.0, fps1=59.0), "para-dof": _method(7.5)}}
    lines, checks = object_section("mouse", res, None, Path("results"))
    assert checks[0].startswith("| mouse | seq / para <= 0.85 | 0.800 (4.00 / 5.00 mm) | met")
    assert "para <= baseline | 5.00 vs 6.00 mm | met" in checks[1]
    assert "59 FPS | **missed**" in checks[2]
    seq_row = next(row for row in lines if row.startswith("| deep-L2S-seq |"))
    assert seq_row.endswith(f"| {PAPER['mouse']['deep-L2S-seq']:.2f} |")  # the paper's real-data figure beside ours
    assert "| 8.00 (9/10) | 100 | 1000 | 30 |" in next(row for row in lines if row.startswith("| CNN-baseline |"))
    assert "| mouse | 5.00 | 7.50 | 1.50 |" in twists_section({"mouse": res})


def test_hand_rows_use_nyu14_everywhere_and_a_missed_gain_is_flagged() -> None:
    res = {"test_frames": 10, "table_set": "nyu14", "methods": {"baseline": _method(15.0), "para": _method(16.0), "seq": _method(15.5)}}
    lines, checks = object_section("hand", res, None, Path("results"))
    assert "0.971 (16.50 / 17.00 mm) | **missed**" in checks[0]  # NYU-14 means, not all keypoints'
    assert "17.00 vs 16.00 mm | **missed**" in checks[1]
    assert next(row for row in lines if row.startswith("| deep-L2S-seq |")).startswith("| deep-L2S-seq | 16.50 | 15.50 |")
