"""Inference on full frames, bad inputs, the evaluation report and ONNX export on tiny runs."""

from __future__ import annotations

import time
from dataclasses import astuple, replace
from pathlib import Path

import numpy as np
import pytest
import torch

from infer.estimator import PoseEstimator
from infer.evaluate import evaluate
from infer.export import export_onnx
from synth.camera import Intrinsics
from synth.shards import Split
from train.config import resolve
from train.data import prepare
from train.loop import train
from train.run import load_model
from train.seq import train_seq


@pytest.fixture(scope="module")
def runs(tiny_data: Path, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    for method in ("baseline", "para"):
        train(resolve("mouse", method, "tiny", [f"data={tiny_data}", f"runs={root}", "steps=300", "eval_every=300"]), progress=False)
    train_seq(resolve("mouse", "seq", "tiny", [f"data={tiny_data}", f"runs={root}", "steps=300"]), progress=False)
    return root


def _camera(split: Split, i: int = 0) -> Intrinsics:
    """Sample i's full-frame camera (synth draws one per shard)."""
    return Intrinsics.from_array(split[i]["frame_intrinsics"])


def test_estimate_recovers_rendered_full_frames(runs: Path, tiny_data: Path) -> None:
    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    split = Split(tiny_data / "mouse" / "test_full")
    errs = []
    for i in range(len(split)):
        s, k = split[i], _camera(split, i)
        res = est.estimate(s["full"], k)
        assert res.found, res.reason
        assert np.linalg.norm(res.center - s["keypoints"].mean(0)) < 60  # detection found the mouse
        errs.append(np.linalg.norm(res.keypoints - s["keypoints"], axis=-1).mean())
    # mm; loose, for a tiny model trained on cage crops: 48.1 on the 6 PrimeSense frames of an open square that
    # test_full's one shard has drawn since shards take cameras in turn (the draw before passed under 45)
    assert np.mean(errs) < 60, errs
    batch = est.estimate_batch([split[0]["full"], split[1]["full"].astype(np.float32)], [_camera(split, 0), _camera(split, 1)])
    assert np.allclose(batch[0].keypoints, est.estimate(split[0]["full"], _camera(split, 0)).keypoints, atol=1e-3)


@pytest.mark.parametrize("bad,match", [
    (np.zeros((480, 640), np.int8), "dtype int8"),
    (np.zeros((480, 640, 3), np.uint16), "shape"),
    (np.full((480, 640), np.nan, np.float32), "NaN or inf"),
    (np.full((480, 640), np.inf), "NaN or inf"),
    ([[1, 2], [3, 4]], "numpy array"),
])
def test_bad_frames_are_clear_errors(runs: Path, bad, match: str) -> None:
    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    with pytest.raises(ValueError, match=match):
        est.estimate(bad, (570.0, 570.0, 320.0, 240.0))


def test_empty_frames_say_no_object(runs: Path) -> None:
    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    k = (570.0, 570.0, 320.0, 240.0)
    zero = est.estimate(np.zeros((480, 640), np.uint16), k)
    assert not zero.found and "all-zero" in zero.reason
    far = est.estimate(np.full((480, 640), 9000, np.uint16), k)
    assert not far.found and "no object" in far.reason


@pytest.mark.parametrize("intr,match", [
    (None, "missing"), ({"fx": 570.0}, "missing"), ((-5.0, 570.0, 320.0, 240.0), "positive finite"),
    ((570.0, 570.0, 5000.0, 240.0), "far outside"), (Intrinsics(570, 570, 320, 240, 320, 240), "made for 320x240"),
])
def test_bad_intrinsics_are_clear_errors(runs: Path, intr, match: str) -> None:
    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    with pytest.raises(ValueError, match=match):
        est.estimate(np.full((480, 640), 600, np.uint16), intr)


def test_eval_writes_every_report_file(runs: Path, tiny_data: Path, tmp_path: Path) -> None:
    res = evaluate("mouse", runs, tiny_data, tmp_path, "tiny")
    folder = tmp_path / "mouse"
    for name in ("report.md", "results.json", "cdf_max.png", "cdf_mean.png", "per_keypoint.png", "gallery.png",
                 "worst.png", "seq_refinement.png"):
        assert (folder / name).stat().st_size > 200, name
    assert set(res["methods"]) == {"baseline", "para", "seq"}
    split = Split(tiny_data / "mouse" / "test")
    gt = split.batch(np.arange(len(split)), keys=("keypoints",))["keypoints"]
    cfg, skel, model, cube = load_model(runs / "mouse" / "para-tiny")  # the eager network, not the estimator's traced graph
    data = prepare(tiny_data / "mouse" / "test", skel, cfg)
    with torch.no_grad():
        own = (model(data.images, data.centers).double() * cube / 2 + data.centers[:, None].double()).numpy()
    assert res["methods"]["para"]["sets"]["all"]["mean_mm"] == pytest.approx(np.linalg.norm(own - gt, axis=-1).mean(), rel=1e-4)
    for r in res["methods"].values():
        ff = r["full_frames"]
        assert r["fps_batch1"] > 0 and ff["frames_with_object"] + ff["frames_without_object"] == 6 and ff["found"] <= 6
        bg = ff["with_background"]  # test_full stores each frame's empty view: the same frames measured with it
        assert bg["frames_with_object"] == ff["frames_with_object"] and bg["found"] <= bg["frames_with_object"]
    seq = res["methods"]["seq"]
    assert seq["stages_reset"] is not None and len(seq["stages_reset"]) <= seq["stages"]
    assert seq["stages"] == len(load_model(Path(seq["run"]))[2].stages)  # the network's own stages (keypoints x sweeps)
    text = (folder / "report.md").read_text()
    assert "| deep-L2S-seq |" in text and "| CNN-baseline |" in text and "% found)" in text and "with its empty view" in text
    assert "stages reset to the identity by validation" in text


@pytest.mark.parametrize("method", ["para", "seq"])
def test_onnx_matches_torch(runs: Path, tmp_path: Path, method: str) -> None:
    out = export_onnx(runs / "mouse" / f"{method}-tiny", tmp_path / f"{method}.onnx", batch=3)
    assert out["max_abs_diff"] < 1e-4, out


def test_predict_cli_reads_16bit_png(runs: Path, tiny_data: Path, tmp_path: Path, capsys) -> None:
    import json

    import cv2

    from infer.__main__ import main

    split = Split(tiny_data / "mouse" / "test_full")
    s = split[0]
    frame, run = tmp_path / "frame.png", str(runs / "mouse" / "para-tiny")
    cv2.imwrite(str(frame), s["full"])
    assert (s["full"].shape[1], s["full"].shape[0]) == (640, 480)  # the sidecar's camera: its intrinsics are the default
    assert main(["predict", str(frame), "--run", run]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["found"] and list(out["keypoints_mm"]) == ["head", "neck", "back", "hip", "tail_base"]
    truth = s["keypoints"].mean(0)
    assert np.linalg.norm(np.array(list(out["keypoints_mm"].values())).mean(0) - truth) < 40.0  # mm, the rendered labels
    assert 0.0 <= out["confidence"] <= 1.0 and (tmp_path / "frame.overlay.png").is_file()
    cv2.imwrite(str(tmp_path / "rgb.png"), np.zeros((8, 8, 3), np.uint8))
    assert main(["predict", str(tmp_path / "rgb.png"), "--run", run]) == 1
    assert "expected a 16-bit depth PNG" in capsys.readouterr().err
    assert main(["predict", str(frame), "--run", run, "--camera", "kinect2"]) == 1  # a camera of another resolution
    assert "is 512x424 but" in capsys.readouterr().err


def test_predict_cli_ignores_what_its_background_holds(runs: Path, tiny_data: Path, tmp_path: Path, capsys) -> None:
    import json

    from infer.__main__ import main

    s = Split(tiny_data / "mouse" / "test_full")[0]  # found without a background (the test above)
    empty, stack = tmp_path / "empty.npy", tmp_path / "empty_stack.npy"
    np.save(empty, s["background"])
    np.save(stack, np.stack([s["full"], s["background"], s["background"]]))  # the mouse in one of three: the median is the view
    run = str(runs / "mouse" / "para-tiny")
    np.save(tmp_path / "frame.npy", s["full"])
    assert main(["predict", str(tmp_path / "frame.npy"), "--run", run, "--background", str(tmp_path / "frame.npy")]) == 0
    assert not json.loads(capsys.readouterr().out)["found"]  # the mouse is in its own background: nothing moved
    for bg in (empty, stack):
        assert main(["predict", str(tmp_path / "frame.npy"), "--run", run, "--background", str(bg)]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["found"] and np.linalg.norm(np.array(out["center_mm"]) - s["keypoints"].mean(0)) < 40.0
    np.save(tmp_path / "small.npy", s["background"][:100])
    assert main(["predict", str(tmp_path / "frame.npy"), "--run", run, "--background", str(tmp_path / "small.npy")]) == 1
    assert "expected the frame's (480, 640)" in capsys.readouterr().err


@pytest.mark.parametrize("backend", ["onnxruntime", "torch"])
def test_compiled_networks_give_the_eager_models_keypoints(runs: Path, backend: str) -> None:
    """seq's network through ONNX Runtime (one export: a session for batch 1, one for the others) or torch's traced
    graphs (one per shape) gives the eager model's keypoints on inputs it was not built on."""
    import torch

    est = PoseEstimator.load(runs / "mouse" / "seq-tiny", backend=backend)
    torch.manual_seed(3)
    for p in est.model.stages.parameters():  # trained stages may be near zero: make every stage act
        p.data.add_(0.05 * torch.randn_like(p))
    px = est.cfg.model_px  # seq: its fine crop
    for b in (1, 5):
        images, centers = torch.rand(b, 1, px, px) * 2 - 1, torch.tensor([[5.0, -3.0, 650.0]]).repeat(b, 1)
        est.predict_crops(images, centers)  # built on this input...
        other = torch.rand(b, 1, px, px) * 2 - 1  # ...and checked on another
        with torch.no_grad():
            eager = est.model(other, centers).double() * est.cube_mm / 2 + centers.double()[:, None]
        assert np.abs(est.predict_crops(other, centers) - eager.numpy()).max() < 1e-3  # mm
    assert not est.net.fell_back
    assert (len(est.net.sessions), len(est.net.exports), len(est.net.graphs)) == ((2, 1, 0) if backend == "onnxruntime" else (0, 0, 2))


def test_a_seq_run_recentres_with_its_para_alone(runs: Path) -> None:
    """The passes that only re-centre the cube run a seq network's para on seq's crop: the same keypoints as the whole
    seq network with no stage applied (Seq.refine's path, the oracle), through ONNX Runtime; a para run has one network."""
    import torch

    est = PoseEstimator.load(runs / "mouse" / "seq-tiny")
    torch.manual_seed(4)
    for p in est.model.stages.parameters():  # stages that act, so that the full network differs from its para
        p.data.add_(0.05 * torch.randn_like(p))
    px = est.cfg.model_px
    images, centers = torch.rand(3, 1, px, px) * 2 - 1, torch.tensor([[5.0, -3.0, 650.0]]).repeat(3, 1)
    with torch.no_grad():
        no_stage = est.model(images, centers, upto=0).double() * est.cube_mm / 2 + centers.double()[:, None]
    first, full = est.predict_crops(images, centers, first=True), est.predict_crops(images, centers)
    assert np.abs(first - no_stage.numpy()).max() < 1e-3 and np.abs(full - first).max() > 0.1  # mm
    assert est.first_net is not est.net and not est.first_net.fell_back
    para = PoseEstimator.load(runs / "mouse" / "para-tiny")
    assert para.first_net is para.net


def test_calls_per_second_leaves_out_a_graph_s_slow_first_calls():
    """A callable whose first two calls are slow (as a traced graph's) times at its steady rate."""
    from infer.timing import calls_per_second

    calls = []

    def fn():
        calls.append(1)
        time.sleep(0.1 if len(calls) <= 2 else 0.005)

    rate = calls_per_second(fn, repeats=1)
    assert 100 < rate < 205, rate  # steady: 1 / 5 ms = 200; timing the second call would give 10


def test_recentring_on_the_true_keypoints_gives_the_training_centre(runs: Path, tiny_data: Path) -> None:
    """The second pass centres its cube on a full frame where train.data centres the same sample's
    stored view (their sensor noise differs, so the images are not compared pixel by pixel)."""
    from train.data import prepare

    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    folder = tiny_data / "mouse" / "test_full"
    split = Split(folder)
    oracle = prepare(folder, est.skel, est.cfg, cache=False)
    offsets = []
    for i in range(len(split)):
        s = split[i]
        _, center = est.crop_around(s["full"], _camera(split, i), s["keypoints"])
        offsets.append(np.linalg.norm(center - oracle.centers[i].numpy()))
    # mm; the floor is fitted to a different view (the frame's window against the crop's, each with its
    # own sensor noise), so a frame beside an arena wall or equipment can be ~20 mm off: 6 frames gave a
    # median of 5.8 mm with the lab arenas (3.4 with the plain cage walls before them); since shards take cameras
    # in turn, the 6 are PrimeSense frames of an open square, in view, and gave 2.6-34.7 mm, median 18.9 (a gap)
    assert np.median(offsets) < 22.0, offsets


def test_frame_sizes_are_the_frames_own_without_reading_them(tiny_data: Path) -> None:
    from infer.fullframe_eval import frame_sizes

    split = Split(tiny_data / "mouse" / "test_full")
    idx = list(range(len(split)))
    assert frame_sizes(split, idx) == [(split[i]["full"].shape[1], split[i]["full"].shape[0]) for i in idx]


def test_recrop_by_training_s_rule_is_the_training_centred_crop(runs: Path, tiny_data: Path) -> None:
    """A run without a chosen rule re-centres exactly as before: the crop and centre of
    :meth:`PoseEstimator.crop_at` (training's centring) around the estimate's centroid."""
    from infer.recentring import TRAINING

    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    assert est.recentring == TRAINING
    split = Split(tiny_data / "mouse" / "test_full")
    for i in range(3):
        s = split[i]
        kp = s["keypoints"].astype(np.float64) + np.array([12.0, -8.0, 5.0])  # an estimate a little off
        img, c = est.recrop(s["full"].astype(np.float32), _camera(split, i), kp)
        want_img, want_c = est.crop_at(s["full"].astype(np.float32), _camera(split, i), kp.mean(0))
        np.testing.assert_allclose(c, want_c, rtol=0, atol=1e-9)  # mm: the same centre, up to the order of float sums
        np.testing.assert_array_equal(img, want_img)


def test_a_crop_takes_the_floor_of_its_refinement_s_last_step(runs: Path, tiny_data: Path) -> None:
    """crop_at's centre is training's two refinement steps, and its image is training's crop there with
    the floor that :func:`train.preprocess.floor_plane` fits around the second step's start (the oracle:
    the preprocessing functions themselves), not one fitted again at the crop's centre."""
    from infer.estimator import training_plane
    from train.preprocess import floor_plane, object_crop, refine_center

    est = PoseEstimator.load(runs / "mouse" / "para-tiny")
    split = Split(tiny_data / "mouse" / "test_full")
    other = 0  # pixels where a floor fitted again at the crop's centre differs: the test tells the two apart
    for i in range(len(split)):
        s, k = split[i], _camera(split, i)
        d = s["full"].astype(np.float32)
        c0 = s["keypoints"].astype(np.float64).mean(0) + np.array([40.0, 0.0, 0.0])  # a guess 40 mm off
        c1 = refine_center(d, k, c0, est.cube_mm, est.cfg.gate_mm, est.floor, 1, fit=training_plane)
        c2 = refine_center(d, k, c0, est.cube_mm, est.cfg.gate_mm, est.floor, 2, fit=training_plane)
        plane = floor_plane(d, k, c1, est.cube_mm, fit=training_plane)
        want = object_crop(d, k, c2, est.cube_mm, est.cfg.model_px, est.floor, plane=plane)
        img, c = est.crop_at(d, k, c0)
        np.testing.assert_allclose(c, c2, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(img, want)
        other += int((object_crop(d, k, c2, est.cube_mm, est.cfg.model_px, est.floor, fit=training_plane) != want).sum())
    assert other > 0  # 63 pixels over the 6 frames when written


def test_the_chosen_re_centring_is_the_one_the_whole_pipeline_s_own_errors_choose(runs: Path, tiny_data: Path, tmp_path: Path) -> None:
    """calibrate's per-rule means are the estimator's own full-frame errors with that rule set (the
    oracle: PoseEstimator.estimate on each frame), run_rule on those per-frame errors is the rule chosen,
    and a reload uses it."""
    import shutil

    from infer import recentring

    run = tmp_path / "para-tiny"
    shutil.copytree(runs / "mouse" / "para-tiny", run)  # calibrate writes into the run folder
    folder = tiny_data / "mouse" / "test_full"
    est = PoseEstimator.load(run)

    def own(d: np.ndarray, k, background=None, learned: bool = True, second_look: bool = False):  # its own, not geometric
        g = est.geometric(d, k, background)
        return replace(g, center=g.center + [6.0, -4.0, 0.0]) if learned and g.found else g

    est.detect = own
    kps = list(range(est.skel.num_keypoints))
    got = recentring.calibrate(est, folder, kps)
    split = Split(folder)
    assert got["frames"] == len(split)  # every tiny full frame holds the mouse and is found
    assert len(got["candidates"]) == len(recentring.options())
    per_frame = {}  # (iters, pull, passes) -> per-frame errors of the options that run every pass
    for c in got["candidates"]:
        if c["passes"] == 3 and c["settle"] == 0.02 or c["settle"] == 0:  # 20 of 45 options: the test's time
            rule = recentring.Recentring(c["iters"], c["pull"], c["passes"], c["settle"])
            est.recentring = rule
            assert est.recentre == c["passes"]
            errs = [np.linalg.norm(est.estimate(split[i]["full"], _camera(split, i)).keypoints - split[i]["keypoints"], axis=-1).mean()
                    for i in range(len(split))]
            assert c["mean_mm"] == pytest.approx(np.mean(errs), abs=1e-3), rule.label
            if c["settle"] == 0:
                per_frame[(c["iters"], c["pull"], c["passes"])] = np.array(errs)
    geo = [i for i in range(len(split)) if np.linalg.norm(est.geometric(split[i]["full"], _camera(split, i)).center
                                                          - split[i]["center"]) <= 0.5 * est.cube_mm]
    assert got["frames_geometric"] == len(geo) > 0
    for c in got["candidates"][-2:]:  # from the geometric detector's starts: its own estimates (the centroid, 3 passes)
        est.recentring = recentring.Recentring(c["iters"], c["pull"], c["passes"], c["settle"])
        out = est.estimate_batch([split[i]["full"] for i in geo], [_camera(split, i) for i in geo], learned=False)
        errs = [np.linalg.norm(e.keypoints - split[i]["keypoints"], axis=-1).mean() for e, i in zip(out, geo, strict=True)]
        assert c["mean_mm_geometric"] == pytest.approx(np.mean(errs), abs=1e-3), est.recentring.label
    chosen, keys = recentring.Recentring(**got["chosen"]), ("iters", "pull", "passes", "settle")
    def both(c: dict, key: str) -> float:  # over the detections' starts, those 1/3 cube off and the geometric detector's
        return (c[key] + c[f"{key}_offset"] + c[f"{key}_geometric"]) / 3

    low = min(both(c, "mean_mm") for c in got["candidates"])
    near = [c for c in got["candidates"] if both(c, "mean_mm") <= low * (1 + recentring.PASS_GAIN)]
    picked = next(c for c in got["candidates"] if {k: c[k] for k in keys} == got["rough"])
    assert picked in near and both(picked, "passes_used") == min(both(c, "passes_used") for c in near)  # fewest passes near the lowest
    errors = np.stack([np.stack([per_frame[(r.iters, r.pull, p)] for p in range(1, recentring.MAX_PASSES + 1)], -1)
                       for r in recentring.CANDIDATES], 1)  # (F, C, P), from estimate() itself
    j, passes = recentring.run_rule(errors)
    assert chosen.settle == 0 and (chosen.iters, chosen.pull, chosen.passes) == (*astuple(recentring.CANDIDATES[j])[:2], passes)
    assert got["starts"] == "any"  # the tiny run has no verifier: its own detections are what the rule was chosen on
    assert PoseEstimator.load(run).recentring == chosen and PoseEstimator.load(run).recentre == chosen.passes
    assert PoseEstimator.load(run).rough == recentring.Recentring(**got["rough"]) and not PoseEstimator.load(run).vouched_starts
    assert PoseEstimator.load(run, recentre=0).recentre == 0  # given, it wins over the run's
