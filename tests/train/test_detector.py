"""The learned centre detector's targets, grid and decoding (train/detector.py), against
independent oracles: synth.camera.project for the centre, plain arithmetic for the grid."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synth.camera import Intrinsics, project
from train.detector import OUT_STRIDE, CentreNet, GridMap, centre_target, choose_threshold, decode, grid_input, pad4, sample_centre

K = Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480)


def test_heatmap_target_peaks_at_the_projected_keypoint_centroid():
    rng = np.random.default_rng(0)
    for _ in range(20):
        kp = np.array([rng.uniform(-150, 150), rng.uniform(-100, 100), rng.uniform(550, 950)]) + rng.normal(0, 20, (5, 3))
        gm = GridMap.of(K, 70.0)
        xy, z = sample_centre({"keypoints": kp.astype(np.float32), "present": np.uint8(1)}, K, gm)
        heat, off, cell = centre_target(xy, gm.h, gm.w, 1.2)
        u, v = project(K, kp.astype(np.float32).mean(0).astype(np.float64))  # the oracle
        i, j = np.unravel_index(np.argmax(heat), heat.shape)
        assert heat[i, j] == 1.0 and (i, j) == cell
        assert abs(gm.cols[j] - u) <= gm.sx / 2 + 1 and abs(gm.rows[i] - v) <= gm.sy / 2 + 1
        back = gm.to_frame(np.array([j, i]) + off)
        np.testing.assert_allclose(back, [u, v], atol=1e-3)
        assert abs(z - kp.mean(0)[2]) < 1e-3


def test_absent_frame_has_an_all_zero_heatmap():
    gm = GridMap.of(K, 70.0)
    xy, _ = sample_centre({"keypoints": np.full((5, 3), np.nan, np.float32), "present": np.uint8(0)}, K, gm)
    heat, off, cell = centre_target(xy, gm.h, gm.w, 1.2)
    assert xy is None and cell is None and not heat.any() and not off.any()


def test_grid_samples_the_frame_at_a_fixed_focal_length_relative_to_its_median():
    for k in (K, Intrinsics(365.5, 365.5, 254.9, 205.4, 512, 424), Intrinsics(639.0, 639.0, 640.0, 360.0, 1280, 720)):
        gm = GridMap.of(k, 70.0)
        assert abs(gm.w - k.width * 70 / k.fx) <= 0.5 and abs(gm.h - k.height * 70 / k.fy) <= 0.5
        depth = np.full((k.height, k.width), 800.0, np.float32)
        depth[: k.height // 3, : k.width // 4] = 650.0  # a raised block, a third of the rows
        depth[-5:, :] = 0  # missing depth
        x = grid_input(depth, gm, 150.0, 4.0, 5)
        assert x.shape == (3, gm.h, gm.w)
        sampled = depth[gm.rows[:, None], gm.cols[None, :]]
        raised = sampled == 650.0
        np.testing.assert_allclose(x[0][raised], -1.0, atol=1e-6)  # (650 - 800) / 150: the median is the floor
        inner = raised & np.roll(raised, 2, 0) & np.roll(raised, -2, 0) & np.roll(raised, 2, 1) & np.roll(raised, -2, 1)
        edge = raised & ~inner & (np.arange(gm.h)[:, None] > 2) & (np.arange(gm.w)[None, :] > 2)
        np.testing.assert_allclose(x[1][inner], 0.0, atol=1e-6)  # nothing farther within 2 cells
        np.testing.assert_allclose(x[1][edge], -1.0, atol=1e-6)  # the floor within 2 cells
        assert np.all(x[:, sampled == 0] == 0)


def test_decode_recovers_the_target_centre_from_a_perfect_output():
    gm = GridMap.of(K, 70.0)
    h, w = -(-gm.h // OUT_STRIDE), -(-gm.w // OUT_STRIDE)
    for xy in (np.array([10.3, 20.8]), np.array([70.6, 5.1])):
        heat, off, (i, j) = centre_target((xy + 0.5) / OUT_STRIDE - 0.5, h, w, 1.0)
        out = torch.full((3, h + 3, w + 3), 5.0)  # padding (as pad4's) with a higher peak than the frame's
        out[0, :h, :w] = torch.logit(torch.from_numpy(heat).clamp(min=1e-4) * 0.9)
        out[1, i, j], out[2, i, j] = float(off[0]), float(off[1])
        score, got = decode(out, gm.h, gm.w)
        assert abs(score - 0.9) < 1e-5
        np.testing.assert_allclose(got, xy, atol=1e-5)


def test_network_output_has_half_the_padded_grid():
    x = pad4(torch.zeros(1, 3, 59, 79))
    assert x.shape[-2:] == (60, 80)
    assert CentreNet(8).eval()(x).shape == (1, 3, 30, 40)


def test_threshold_sits_in_the_gap_between_empty_and_object_scores():
    thr = choose_threshold(np.array([0.6, 0.8, 0.9]), np.array([0.1, 0.3]))
    assert 0.3 < thr < 0.6
    thr = choose_threshold(np.array([0.2, 0.8, 0.9]), np.array([0.1, 0.5]))  # one miss is cheaper than one false positive
    assert 0.5 < thr < 0.8


def test_frames_trains_on_the_first_frames_of_the_split_alone(tiny_data, tmp_path) -> None:
    """detector setting frames=N: the grids and the reference depth come from the split's first N frames only."""
    import json

    from synth.shards import Split
    from train.detector import config_for, load_splits, train

    root = tiny_data / "mouse"
    assert len(load_splits(root, "test_full", config_for("mouse"), 4).inputs) == 4
    kp = Split(root / "test_full").batch(np.arange(6), keys=("keypoints",))["keypoints"].mean(1)[:, 2]
    for frames, want in ((3, np.median(kp[:3])), (0, np.median(kp))):
        run = train(config_for("mouse", ["steps=0", f"frames={frames}"]), tiny_data, tmp_path / str(frames), "test_full", "test_full",
                    progress=False)
        assert json.loads((run / "config.json").read_text())["z_ref_mm"] == pytest.approx(float(want), rel=1e-6)
    assert np.median(kp[:3]) != np.median(kp)
