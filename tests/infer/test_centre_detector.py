"""The learned centre detector at inference (infer/centre_detector.py): the 3D centre from a peak
against back-projection, and a detector trained briefly on drawn scenes (a floor, raised wall
tops, a rounded body; drawn with numpy rather than rendered, so the test is seconds and its truth
exact) finding the body on scenes it did not see and saying "absent" on empty ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from infer.centre_detector import CentreDetector, centre_from_peak
from infer.detect import Target
from infer.estimator import DETECTOR_RUN, find_detector
from infer.reach import Reach
from synth.camera import Intrinsics, project
from train.detector import (
    OUT_STRIDE,
    CentreNet,
    DetectorConfig,
    GridMap,
    Grids,
    build,
    choose_threshold,
    fit,
    frame_median,
    grid_input,
    load_detector,
    sample_centre,
    validate,
)
from train.members import Members
from train.run import CONFIG, save_json, save_weights

K = Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480)
SMALL = Intrinsics(285.15, 285.15, 159.75, 119.75, 320, 240)  # drawn scenes: half of K (the grid is the same)
CUBE = 150.0
# Only ``depth`` (how deep the centre lies under the surface seen) matters to the learned detector.
REACH = Reach(90.0, (0.0, 3.0), 120.0, 15.0, (1500.0, 4000.0), 25.0, 10.0, 25.0, "top")


def test_centre_from_a_peak_is_the_back_projection_of_its_pixel_at_its_depth():
    depth = np.full((480, 640), 700.0, np.float32)
    for uv in ((100.0, 50.0), (320.0, 240.0), (600.4, 470.2)):
        c = centre_from_peak(depth, K, np.array(uv), 4.0, 0.0)
        np.testing.assert_allclose(c, [(uv[0] - K.cx) / K.fx * 700, (uv[1] - K.cy) / K.fy * 700, 700], atol=1e-9)
        deeper = centre_from_peak(depth, K, np.array(uv), 4.0, 12.0)
        assert abs(np.linalg.norm(deeper - c) - 12.0) < 1e-9
        np.testing.assert_allclose(project(K, deeper), uv, atol=1e-9)  # moved along the ray
    assert centre_from_peak(np.zeros((480, 640), np.float32), K, np.array([5.0, 5.0]), 4.0, 0.0) is None


def test_a_peak_beside_the_object_takes_its_second_centre_on_the_object_not_on_what_is_behind() -> None:
    """A hand-sized plate at 500 mm before a wall at 900 and a peak 10 px off its edge: the first centre (half a grid
    cell's window, the 25th percentile) lies on the wall, the second (the wider window's 10th percentile) on the plate;
    both on the peak's ray (the oracle: the scene's depths and back-projection)."""
    from infer.centre_detector import SECOND_QUANTILE, SECOND_WINDOW_CELLS

    depth = np.full((480, 640), 900.0, np.float32)
    depth[200:300, 250:330] = 500.0  # 80 x 100 px: about 70 x 88 mm at 500 mm
    uv, cell = np.array([340.0, 250.0]), 8.0  # 10 px right of the plate; a grid cell of 8 px
    first = centre_from_peak(depth, K, uv, 0.5 * cell, 20.0)
    second = centre_from_peak(depth, K, uv, SECOND_WINDOW_CELLS * cell, 20.0, SECOND_QUANTILE)
    ray = np.array([(uv[0] - K.cx) / K.fx, (uv[1] - K.cy) / K.fy, 1.0])
    np.testing.assert_allclose(first, ray * 900 + 20 * ray / np.linalg.norm(ray), atol=1e-9)
    np.testing.assert_allclose(second, ray * 500 + 20 * ray / np.linalg.norm(ray), atol=1e-9)


def scene(rng: np.random.Generator, present: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """A top view (camera :data:`SMALL`): floor at 650-850 mm, 1-3 wall tops (long, 10-25 mm wide,
    100-300 mm nearer), and with ``present`` an ellipsoid body 70-90 x 25-35 mm, 25 mm high; (depth
    (240, 320) mm, its centre (3,) mm: 10 mm under the body's top, as :data:`REACH` says)."""
    k = SMALL
    floor = rng.uniform(650, 850)
    depth = np.full((k.height, k.width), floor, np.float32)
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float32)
    for _ in range(rng.integers(1, 4)):
        width = rng.uniform(10, 25) * k.fx / floor
        if rng.random() < 0.5:
            r0 = rng.uniform(0, k.height)
            depth[(v[:, 0] > r0) & (v[:, 0] < r0 + width)] = floor - rng.uniform(100, 300)
        else:
            c0 = rng.uniform(0, k.width)
            depth[:, (u[0] > c0) & (u[0] < c0 + width)] = floor - rng.uniform(100, 300)
    depth *= rng.uniform(0.995, 1.005, depth.shape).astype(np.float32)
    if not present:
        return depth, None
    uc, vc = rng.uniform(0.12, 0.88) * k.width, rng.uniform(0.15, 0.85) * k.height
    a, b = rng.uniform(35, 45) * k.fx / floor, rng.uniform(12, 17) * k.fx / floor
    th = rng.uniform(0, np.pi)
    x, y = (u - uc) * np.cos(th) + (v - vc) * np.sin(th), -(u - uc) * np.sin(th) + (v - vc) * np.cos(th)
    r2 = (x / a) ** 2 + (y / b) ** 2
    body = floor - 25 * np.sqrt(np.clip(1 - r2, 0, 1))
    depth = np.where(r2 < 1, np.minimum(depth, body), depth)
    top = floor - 25
    return depth.astype(np.float32), np.array([(uc - k.cx) / k.fx * (top + 10), (vc - k.cy) / k.fy * (top + 10), top + 10])


def grids(rng: np.random.Generator, n: int, cfg: DetectorConfig) -> tuple[Grids, list[np.ndarray], list[np.ndarray | None]]:
    g, frames, truths = Grids([], [], [], [], [], []), [], []
    gm = GridMap.of(SMALL, cfg.grid_focal)
    for i in range(n):
        d, c = scene(rng, i % 4 != 0)  # a quarter empty
        s = {"keypoints": np.full((5, 3), np.nan) if c is None else np.tile(c, (5, 1)), "present": np.uint8(c is not None)}
        xy, z = sample_centre(s, SMALL, gm)
        g.inputs.append(grid_input(d, gm, cfg.cube_mm, cfg.depth_clip, cfg.window)), g.centres.append(xy), g.depths.append(z)
        g.maps.append(gm), g.ks.append(SMALL), g.medians.append(frame_median(d, gm))
        frames.append(d), truths.append(c)
    return g, frames, truths


def _train(depth_head: bool) -> tuple[CentreDetector, DetectorConfig]:
    torch.set_num_threads(1)
    cfg = DetectorConfig(cube_mm=CUBE, z_ref_mm=750.0, cube_cells=10.0, width=8, patch=44, steps=300, batch=16, lr=1e-2,
                         depth_head=depth_head)
    rng = np.random.default_rng(0)
    g, _, _ = grids(rng, 96, cfg)
    model, _ = fit(cfg, g, progress=False, rng=rng)
    val, _, _ = grids(np.random.default_rng(1), 32, cfg)
    v = validate(model, val, cfg)
    thr = choose_threshold(v["scores"][v["present"]], v["scores"][~v["present"]])
    cfg = DetectorConfig(**{**cfg.__dict__, "threshold": thr})
    target = Target("top", CUBE, 0.0, REACH)
    return CentreDetector(cfg, model.eval(), target), cfg


@pytest.fixture(scope="module")
def trained() -> tuple[CentreDetector, DetectorConfig]:
    return _train(False)


def test_a_depth_head_puts_the_centre_at_the_bodys_depth() -> None:
    """With a depth head the centre's depth is the network's (its target: the keypoints' centroid), not the
    depth map's under the peak: on unseen scenes within 4 mm of the truth (1.2 mm here), where the head's
    reference, the frame's median depth (the floor), is 15 mm off: it learned the body's height."""
    det, cfg = _train(True)
    _, frames, truths = grids(np.random.default_rng(2), 24, cfg)
    gm = GridMap.of(SMALL, cfg.grid_focal)
    found = [(d, c, got) for d, c in zip(frames, truths, strict=True) if c is not None and (got := det.detect(d, SMALL)).found]
    head = [abs(got.center[2] - c[2]) for _, c, got in found]
    floor = [abs(frame_median(d, gm) - c[2]) for d, c, _ in found]
    assert len(found) >= 12 and np.median(head) < 4.0 < np.median(floor), (head, floor)


def test_briefly_trained_detector_finds_unseen_bodies_and_rejects_empty_scenes(trained):
    det, cfg = trained
    _, frames, truths = grids(np.random.default_rng(2), 24, cfg)
    errs, false, missed = [], 0, 0
    for d, c in zip(frames, truths, strict=True):
        got = det.detect(d, SMALL)
        if c is None:
            false += got.found
            assert got.found or "below the detector's threshold" in got.reason
        elif got.found:
            errs.append(np.linalg.norm(got.center[:2] - c[:2]))  # across the ray; depth: the body's top + reach
        else:
            missed += 1
    close = sum(e < 30.0 for e in errs)  # mm; a grid cell is ~15 mm here
    assert false == 0 and close >= 3 / 4 * (len(errs) + missed), (false, missed, errs)  # 300 steps on 96 scenes
    assert np.median(errs) < 10.0, errs


def test_peaks_are_torch_s_max_pooled_local_maxima(trained) -> None:
    """each_peak's cells and scores are the local maxima that torch's max-pooling finds in the sigmoid
    heatmap (the oracle, as the detector computed them before), strongest first; one peak is the
    global maximum that decode reports."""
    from torch.nn import functional as F

    from infer.centre_detector import PEAK_CELLS, local_peaks

    det, cfg = trained
    _, frames, _ = grids(np.random.default_rng(3), 6, cfg)
    r, tested = PEAK_CELLS, 0
    for d in frames:
        out, gm, _ = det.heatmap(d, SMALL)
        logits = out[0, : -(-gm.h // OUT_STRIDE), : -(-gm.w // OUT_STRIDE)]
        heat = torch.sigmoid(logits)
        want = (heat == F.max_pool2d(heat[None, None], 2 * r + 1, 1, r)[0, 0]) & (heat >= 0.02)
        got_heat, (rows, cols) = local_peaks(logits.numpy(), r, 0.02)
        np.testing.assert_allclose(got_heat, heat.numpy(), rtol=0, atol=1e-6)
        assert [tuple(c) for c in torch.nonzero(want).tolist()] == list(zip(rows.tolist(), cols.tolist(), strict=True))
        scores = [s for s, _, _ in det.each_peak(d, SMALL, top=50, min_score=0.02)]
        pairs = list(det.each_peak(d, SMALL, top=50, min_score=0.02, second=True))  # each peak, then its second centre
        assert not cfg.depth_head and [s for s, _, _ in pairs] == [s for s in scores for _ in range(2)]
        assert [two for _, _, two in pairs] == [False, True] * len(scores)
        for (_, a, _), (_, b, _) in zip(pairs[::2], pairs[1::2], strict=True):
            np.testing.assert_allclose(project(SMALL, a), project(SMALL, b), atol=1e-6)  # on the peak's own ray
        assert scores == sorted(scores, reverse=True) and len(scores) <= int(want.sum())
        if scores:
            assert scores[0] == pytest.approx(float(heat.max()), abs=1e-6)
        tested += int(want.sum())
    assert tested >= 6  # local maxima compared over the frames


def test_background_hides_a_body_that_did_not_move(trained):
    det, _ = trained
    d, c = scene(np.random.default_rng(5), True)
    assert det.detect(d, SMALL).found
    got = det.detect(d, SMALL, background=d.copy())  # the body is part of the background: nothing moved
    assert not got.found and "background" in got.reason


def test_estimator_finds_a_detector_run_beside_the_pose_run(tmp_path: Path):
    pose = tmp_path / "mouse" / "seq-fast"
    pose.mkdir(parents=True)
    assert find_detector(pose, "auto") is None and find_detector(pose, None) is None
    (tmp_path / "mouse" / DETECTOR_RUN).mkdir()
    (tmp_path / "mouse" / DETECTOR_RUN / "config.json").write_text("{}")
    assert find_detector(pose, "auto") == tmp_path / "mouse" / DETECTOR_RUN
    assert find_detector(pose, "geometric") is None
    with pytest.raises(ValueError, match="not a detector run"):
        find_detector(pose, tmp_path / "nowhere")


def test_members_average_their_networks_and_load_from_their_run(tmp_path: Path) -> None:
    """A detector of two members outputs the mean of its two networks (the oracle: each called on its own), and
    its run folder loads the same network back; one member is a plain CentreNet, as runs made before members load."""
    torch.manual_seed(0)
    x = torch.randn(2, 3, 24, 32)
    one = build(DetectorConfig(width=8))
    assert isinstance(one, CentreNet) and not any(k.startswith("nets.") for k in one.state_dict())
    cfg = DetectorConfig(width=8, members=2, depth_head=True)
    pair = build(cfg).eval()
    assert isinstance(pair, Members)
    with torch.no_grad():
        want = (pair.nets[0](x) + pair.nets[1](x)) / 2
        assert want.shape == (2, 4, 12, 16) and not torch.allclose(pair.nets[0](x), pair.nets[1](x))
        assert torch.allclose(pair(x), want, atol=1e-6)
        save_weights(pair, tmp_path)
        save_json(tmp_path / CONFIG, cfg.__dict__)
        cfg2, back = load_detector(tmp_path)
        assert cfg2.members == 2 and torch.allclose(back(x), want, atol=1e-6)
    with pytest.raises(ValueError, match="members=0"):
        build(DetectorConfig(members=0))
