"""Propose and verify (train/verifier.py, infer/verify.py): labels and the threshold against
hand-computed cases, and a verifier trained briefly on drawn scenes (the centre detector test's
floor, wall tops and body) choosing the body over the wall top it is also offered, and saying
"no object" in empty scenes it did not see."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from infer.detect import Detection, Target
from infer.estimator import RESCUE, RESCUE_MIN, VERIFIER_RUN, PoseEstimator, find_verifier
from infer.verify import Proposal, Verifier, distinct, proposals
from synth.camera import Intrinsics
from tests.infer.test_centre_detector import CUBE, REACH, SMALL, scene
from train.verifier import (
    VOID_REACH,
    CropNet,
    Examples,
    VerifierConfig,
    augment,
    choose_thresholds,
    fit,
    fit_one,
    frame_best,
    frame_cost,
    label_of,
    load_verifier,
    probabilities,
    verifier_input,
    void_edges,
)

CFG = VerifierConfig(cube_mm=CUBE, px=24, width=8, steps=250, batch=32, lr=5e-3)


def test_labels_are_by_distance_to_the_true_centroid_in_cubes():
    truth = np.array([0.0, 0.0, 700.0])
    assert label_of(truth + [0.19 * CUBE, 0, 0], truth, CFG) == 1.0
    assert label_of(truth + [0, 0.3 * CUBE, 0], truth, CFG) is None  # between pos_frac and neg_frac: left out
    assert label_of(truth + [0, 0, 0.41 * CUBE], truth, CFG) == 0.0
    assert label_of(truth, None, CFG) == 0.0  # no object: every proposal is wrong


def test_thresholds_weigh_a_wrong_report_five_times_a_miss_and_trust_agreement_more():
    best = np.array([0.9, 0.8, 0.7, 0.6, 0.3, 0.65, 0.4, 0.35])
    agreed = np.array([False, False, False, False, False, False, True, False])
    right = np.array([True, True, True, False, False, False, True, False])
    present = np.array([True, True, True, True, True, False, True, False])
    t, ta = choose_thresholds(best, agreed, right, present)
    # alone: above 0.65 and up to 0.7 reports the three right frames and nothing wrong; agreed: the
    # one agreed frame (0.4, right) is reported at any threshold up to 0.4
    assert 0.65 < t <= 0.7 and ta <= 0.4, (t, ta)
    assert frame_cost(best, agreed, right, present, t, ta) == 2.0  # frames 3 and 4 missed, nothing wrong
    assert frame_cost(best, agreed, right, present, 0.5, 0.5) == 3 + 5 * 2  # 0.6 and 0.65 reported wrongly
    ex = Examples(np.zeros((3, 2, 1, 1)), np.array([0, 1, 0.0]), np.array([0, 0, 1]), np.array([False, True, False]), np.ones(3, bool))
    best_p, agreed_p, right_p = frame_best(np.array([0.2, 0.9, 0.4]), ex)
    np.testing.assert_allclose(best_p, [0.9, 0.4, 0.0])
    assert right_p.tolist() == [True, False, False] and agreed_p.tolist() == [True, False, False]


def test_near_duplicate_proposals_merge_into_the_first_and_mark_agreement():
    heat, geo = Proposal(np.zeros(3), "heatmap", 0.9), Proposal(np.zeros(3), "geometric", 0.5, plane=(np.array([0, 0, -1.0]), -800.0))
    got = distinct([(np.array([0.0, 0, 700]), heat), (np.array([10.0, 0, 700]), geo), (np.array([100.0, 0, 700]), geo),
                    (np.array([5.0, 0, 700]), heat)], 30.0)
    assert [c[0] for c, _ in got] == [0.0, 100.0]
    assert got[0][1].source == "heatmap+geometric" and got[0][1].agreed and got[0][1].plane[1] == -800.0
    assert not got[1][1].agreed


def nearest_point(d: np.ndarray, k: Intrinsics) -> np.ndarray:
    """The 3D point of the frame's nearest pixel: in these scenes always on a wall top."""
    v, u = np.unravel_index(np.argmin(np.where(d > 0, d, np.inf)), d.shape)
    z = float(d[v, u])
    return np.array([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z + 10.0])


def candidates(d: np.ndarray, c: np.ndarray | None, rng: np.random.Generator) -> list[np.ndarray]:
    """The wall top, a random floor point and (with the body) the body's centre."""
    u, v = rng.uniform(0, SMALL.width), rng.uniform(0, SMALL.height)
    z = float(d[int(v), int(u)])
    out = [nearest_point(d, SMALL), np.array([(u - SMALL.cx) / SMALL.fx * z, (v - SMALL.cy) / SMALL.fy * z, z])]
    return out + ([] if c is None else [c])


def test_void_edges_keep_the_centre_and_make_a_drop_off_or_an_arm_beyond_it():
    """The augmentation that shows a verifier elevated mazes' drop-offs: within VOID_REACH[0] cubes of the centre nothing
    changes, what changes becomes void (+1), and the void is a half-plane or the outside of a strip through the centre
    (so it is the same at mirrored pixels for a strip: checked against the half-plane/strip count of the draws)."""
    px, context = 32, 2.5
    ctx = np.linspace(-0.9, 0.5, px * px, dtype=np.float32).reshape(px, px)
    v, u = np.mgrid[0:px, 0:px] - (px - 1) / 2
    inner = np.hypot(u, v) <= VOID_REACH[0] * px / context
    rng, strips = np.random.default_rng(0), 0
    for _ in range(200):
        out = void_edges(ctx, rng, context)
        changed = out != ctx
        assert changed.any() and not changed[inner].any() and (out[changed] == 1.0).all()
        strips += bool((changed == changed[::-1, ::-1]).all())
    assert 70 <= strips <= 130  # half the draws are strips, symmetric about the centre; a half-plane never is


def test_verifier_augmentation_without_void_draws_as_before():
    """void=0 consumes no random numbers: a run trained before the option existed trains the same again."""
    x = np.random.default_rng(1).uniform(-1, 1, (6, 2, 16, 16)).astype(np.float32)
    old = augment(x, np.random.default_rng(3), True)
    assert np.array_equal(old, augment(x, np.random.default_rng(3), True, void=0.0))
    assert not np.array_equal(old, augment(x, np.random.default_rng(3), True, void=1.0))


def test_a_verifier_of_two_members_is_the_mean_probability_of_two_seeds_and_loads_as_saved(tmp_path: Path):
    """members=2: the networks fit_one trains from seed and seed + 1 (in two processes, to the bit the ones this
    process trains), their probabilities averaged; the run folder loads back to the same outputs."""
    from dataclasses import asdict, replace

    from train.run import save_json, save_weights

    torch.set_num_threads(1)
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (40, 2, 16, 16)).astype(np.float32)
    ex = Examples(x, (x[:, 0].mean((1, 2)) > 0).astype(np.float32), np.arange(40), np.zeros(40, bool), np.ones(40, bool))
    cfg = replace(CFG, px=16, steps=12, seed=3, members=2)
    pair = fit(cfg, ex, progress=False)
    alone = [fit_one(replace(cfg, seed=s), ex, progress=False) for s in (3, 4)]
    with torch.no_grad():
        want = torch.logit((torch.sigmoid(alone[0](torch.from_numpy(x))) + torch.sigmoid(alone[1](torch.from_numpy(x)))) / 2)
        assert torch.allclose(pair(torch.from_numpy(x)), want, atol=1e-5)
        assert not torch.allclose(alone[0](torch.from_numpy(x)), alone[1](torch.from_numpy(x)), atol=1e-3)
        for net, one in zip(pair.nets, alone, strict=True):  # trained in two processes (train.members.fit_each): the same
            assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), one.state_dict().values(), strict=True))
        save_weights(pair, tmp_path)
        save_json(tmp_path / "config.json", asdict(cfg))
        cfg2, loaded = load_verifier(tmp_path)
        assert cfg2.members == 2 and torch.allclose(loaded(torch.from_numpy(x)), want, atol=1e-5)
    with pytest.raises(ValueError, match="members=0: expected at least 1"):
        VerifierConfig(members=0)


class _Logit(torch.nn.Module):
    """A stub member: its logit is the input's first pixel times ``gain``."""

    def __init__(self, gain: float):
        super().__init__()
        self.gain = gain

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, 0, 0, 0] * self.gain


def test_a_pair_s_probability_is_the_mean_of_its_members_even_saturated_and_through_onnx_runtime():
    """Members that are sure (logits to +-30) average to the logit of their mean probability (float64
    oracle), in torch and as ONNX Runtime runs the export (log(Sigmoid) there was 0.06 off at -14)."""
    from infer.runtime import Compiled
    from train.members import Members

    pair = Members([_Logit(1.0), _Logit(1.15)], probabilities=True)
    x = torch.linspace(-26.0, 26.0, 41).reshape(41, 1, 1, 1).repeat(1, 2, 4, 4)
    a = x[:, 0, 0, 0].double()
    want = torch.logit((torch.sigmoid(a) + torch.sigmoid(1.15 * a)) / 2)
    with torch.no_grad():
        assert torch.allclose(pair(x).double(), want, atol=1e-4)
        net = Compiled(pair, "onnxruntime", "pair", None)
        got = torch.cat([net(x[i : i + 1]) for i in range(len(x))]).double()
    assert net.fell_back == "" and torch.allclose(got, want, atol=1e-3), float((got - want).abs().max())


@pytest.fixture(scope="module")
def trained() -> Verifier:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    xs, ys, fs = [], [], []
    for i in range(96):
        d, c = scene(rng, i % 4 != 0)
        for p in candidates(d, c, rng):
            y = label_of(p, c, CFG)
            if y is not None:
                xs.append(verifier_input(d, SMALL, p, CFG)), ys.append(y), fs.append(i)
    model = fit(CFG, Examples(np.stack(xs), np.array(ys, np.float32), np.array(fs), np.zeros(len(fs), bool), np.ones(96, bool)),
                progress=False)
    val = [scene(np.random.default_rng(1), i % 4 != 0) for i in range(32)]
    vx, vy, vf = [], [], []
    for i, (d, c) in enumerate(val):
        for p in candidates(d, c, rng):
            vx.append(verifier_input(d, SMALL, p, CFG)), vy.append(label_of(p, c, CFG) or 0.0), vf.append(i)
    ex = Examples(np.stack(vx), np.array(vy, np.float32), np.array(vf), np.zeros(len(vf), bool), np.array([c is not None for _, c in val]))
    best, agreed, right = frame_best(probabilities(model, ex.inputs), ex)
    thr, _ = choose_thresholds(best, agreed, right, ex.present)
    return Verifier(VerifierConfig(**{**CFG.__dict__, "threshold": thr, "threshold_agreed": thr}), model)


def test_briefly_trained_verifier_prefers_the_body_to_the_wall_top_and_rejects_empty_scenes(trained: Verifier):
    rng = np.random.default_rng(2)
    right, wrong, missed, false = 0, 0, 0, 0
    for i in range(24):
        d, c = scene(rng, i % 4 != 0)
        props = [(p, Proposal(p, "test", 0.0)) for p in candidates(d, c, rng)]
        got = trained.choose(d, SMALL, props)
        if c is None:
            false += got.found
            assert got.found or "below the verifier's threshold" in got.reason
        elif not got.found:
            missed += 1
        elif np.linalg.norm(got.center - c) < 1.0:
            right += 1
        else:
            wrong += 1
    assert false == 0 and wrong == 0 and right >= 16, (right, wrong, missed, false)  # of 18 with a body


def test_estimator_finds_a_verifier_run_beside_the_pose_run(tmp_path: Path):
    pose = tmp_path / "mouse" / "seq-fast"
    pose.mkdir(parents=True)
    assert find_verifier(pose, "auto") is None
    (tmp_path / "mouse" / VERIFIER_RUN).mkdir()
    (tmp_path / "mouse" / VERIFIER_RUN / "config.json").write_text("{}")
    assert find_verifier(pose, "auto") == tmp_path / "mouse" / VERIFIER_RUN
    with pytest.raises(ValueError, match="not a verifier run"):
        find_verifier(pose, tmp_path / "nowhere")


def test_a_verifier_for_another_cube_is_refused(tmp_path: Path):
    from train.run import save_json, save_weights

    save_weights(CropNet(8), tmp_path)
    save_json(tmp_path / "config.json", {**CFG.__dict__, "width": 8, "cube_mm": 50.0})
    with pytest.raises(ValueError, match="trained for a 50 mm cube, the pose run uses 150 mm"):
        Verifier.load(tmp_path, Target("top", CUBE, 0.0, REACH))


class _ByX(Verifier):
    """The real choice and thresholds over a stub network: each centre's probability by its x (mm)."""

    def __init__(self, probs: dict[float, float]):
        super().__init__(VerifierConfig(cube_mm=100.0, threshold=0.9, threshold_agreed=0.5), None)
        self.probs, self.judged = probs, []

    def probabilities_in(self, frames, k, centres) -> np.ndarray:
        self.judged += [float(c[0]) for c in centres]
        return np.array([self.probs[float(c[0])] for c in centres])


class _Proposers:
    """What PoseEstimator.verified asks of its estimator: heatmap peaks, a geometric blob (counted), refinement."""

    cube_mm = 100.0
    refined, verified, rescued = PoseEstimator.refined, PoseEstimator.verified, PoseEstimator.rescued

    def __init__(self, peaks: list[float], blob: float | None, probs: dict[float, float],
                 moves: dict[float, float] | None = None, seconds: tuple[float, ...] = ()):
        self.located: list[float] = []  # the peaks whose 3D centre was asked for
        self.moves = moves or {}  # the pose network's estimate at a centre's x: its keypoints' centroid x (default: there)

        def each_peak(d, k, bg, top, second=False):
            for x in peaks:
                self.located.append(x)
                yield 0.5, np.array([x, 0.0, 700.0]), x in seconds  # ``seconds``: a peak's second centres

        self.centre = SimpleNamespace(each_peak=each_peak, peaks=lambda d, k, bg, top: [(a, b) for a, b, _ in each_peak(d, k, bg, top)])
        self.blob = Detection(None if blob is None else np.array([blob, 0.0, 700.0]), "no blob")
        self.verifier, self.geometric_calls = _ByX(probs), 0

    def refine(self, d, k, c) -> np.ndarray:
        return np.asarray(c, np.float64)

    def crop_at(self, d, k, c) -> tuple[None, np.ndarray]:
        return None, self.centred(d, k, c)

    def centred(self, d, k, c) -> np.ndarray:
        return np.asarray(c, np.float64)

    def predict_batch(self, crops, first: bool = False) -> np.ndarray:
        assert first  # a pass that only re-centres: a seq run's para alone
        return np.array([[[self.moves.get(float(c[0]), float(c[0])), 0.0, 700.0]] * 2 for _, c in crops])

    def geometric(self, d, k, background=None) -> Detection:
        self.geometric_calls += 1
        return self.blob


@pytest.mark.parametrize("prob, found_x, calls", [
    (0.93, None, 1),  # over the threshold 0.9 but not half-way to 1: refused, and no candidate for the verifier's choice
    (0.97, 40.0, 0),  # surer: taken as a peak's centre is
])
def test_a_second_centre_is_taken_only_where_the_verifier_is_surer_of_it(prob: float, found_x: float | None, calls: int) -> None:
    from infer.estimator import SECOND_MARGIN

    assert 0.9 + SECOND_MARGIN * 0.1 == pytest.approx(0.95)
    est = _Proposers([0.0, 40.0], None, {0.0: 0.2, 40.0: prob}, seconds=(40.0,))
    got = est.verified(np.zeros((8, 8), np.float32), SMALL)
    assert est.geometric_calls == calls and got.found == (found_x is not None)
    assert found_x is None or got.center[0] == found_x


@pytest.mark.parametrize("peaks, blob, probs, found_x, calls", [
    ([0.0, 50.0], 90.0, {0.0: 0.95, 50.0: 0.2, 90.0: 0.99}, 0.0, 0),  # a peak clears the threshold: no geometric run
    ([0.0, 50.0, 80.0], 90.0, {0.0: 0.2, 50.0: 0.95, 80.0: 0.99}, 50.0, 0),  # the first peak that clears it, the rest not judged
    ([0.0, 50.0], 5.0, {0.0: 0.6, 50.0: 0.2}, 0.0, 1),  # the blob joins the first peak: both agree, the lower threshold
    ([0.0], 60.0, {0.0: 0.6, 60.0: 0.95}, 60.0, 1),  # the blob on its own is the likeliest
    ([0.0], 60.0, {0.0: 0.6, 60.0: 0.7}, None, 1),  # nothing clears its threshold
    ([], None, {}, None, 1),
])
def test_the_geometric_detector_runs_only_when_no_heatmap_peak_clears_the_verifier(peaks, blob, probs, found_x, calls):
    """Peaks are judged strongest first up to the first the verifier vouches for. Where the geometric detector runs,
    the choice is the verifier's over every proposal at once (the oracle: choose() on all of them)."""
    d, k = np.zeros((8, 8), np.float32), SMALL
    est = _Proposers(peaks, blob, probs)
    got = est.verified(d, k)
    assert est.geometric_calls == calls
    if not calls:  # nor are the later peaks' centres found
        assert est.verifier.judged == est.located == [x for x in peaks if x <= found_x]
    assert got.found == (found_x is not None) and (found_x is None or got.center[0] == found_x)
    if calls:
        every = est.refined(d, k, proposals(d, k, est.centre, est.blob))
        want = _ByX(probs).choose(d, k, every)
        assert (want.found, want.score) == (got.found, got.score) and (not want.found or (want.center == got.center).all())


@pytest.mark.parametrize("peaks, probs, moves, found_x", [
    # refused where proposed, the likeliest re-centred by the pose network and vouched for there
    ([0.0, 200.0], {0.0: 0.3, 200.0: 0.5, 230.0: 0.95}, {200.0: 230.0}, 230.0),
    # only the RESCUE likeliest is tried: the second would clear the threshold once re-centred
    ([0.0, 200.0], {0.0: 0.5, 200.0: 0.3, 20.0: 0.2, 230.0: 0.99}, {0.0: 20.0, 200.0: 230.0}, None),
    # a likeliest under RESCUE_MIN is not re-centred at all
    ([0.0], {0.0: 0.001, 40.0: 0.99}, {0.0: 40.0}, None),
    # an empty scene: re-centred, still nothing
    ([0.0, 200.0], {0.0: 0.1, 200.0: 0.05, 40.0: 0.2}, {0.0: 40.0}, None),
])
def test_refused_candidates_are_judged_again_where_the_pose_network_recentres_them(peaks, probs, moves, found_x):
    """The verifier is sharp to centring, so its likeliest refused candidate is cropped again around the pose network's
    estimate and judged once more: if it clears the threshold it is the detection, at the re-centred cube and with its
    probability; otherwise the verifier's own "no object" stands (hand-computed cases)."""
    assert (RESCUE, RESCUE_MIN) == (1, 0.003)
    d, k = np.zeros((8, 8), np.float32), SMALL
    est = _Proposers(peaks, None, probs, moves)
    got = est.verified(d, k)
    assert got.found == (found_x is not None)
    if found_x is None:
        assert "below the verifier's threshold" in got.reason
    else:
        assert got.center[0] == found_x and got.score == probs[found_x]
    top = max(peaks, key=lambda x: probs[x])
    assert est.verifier.judged[len(peaks):] == ([moves.get(top, top)] if probs[top] >= RESCUE_MIN else [])


@pytest.mark.parametrize("view, background, found", [
    ("top", True, True),  # every candidate refused (the rescue too), but what moved is the object
    ("top", False, False),  # without a background the blob is one more candidate, refused as the others
    ("front", True, False),  # a front view's blob is the nearest layer, no evidence of its own
])
def test_with_a_background_a_top_views_blob_of_what_moved_stands_where_the_verifier_refuses_all(view, background, found):
    """A held-out maze's mouse: the verifier refuses the peak and the blob (0.6 and 0.7 against 0.9, and 0.6 once
    re-centred); a top view with a background takes the geometric detector's blob of what moved, as it is."""
    d, k = np.zeros((8, 8), np.float32), SMALL
    est = _Proposers([0.0], 60.0, {0.0: 0.6, 60.0: 0.7})
    est.target = SimpleNamespace(view=view)
    got = est.verified(d, k, np.zeros((8, 8), np.float32) if background else None)
    assert got.found == found
    if found:
        assert got is est.blob
    else:
        assert "below the verifier's threshold" in got.reason


def test_a_proposal_on_a_fish_mid_water_stays_a_candidate_where_refinement_finds_no_floor():
    """A body filling the ball that the floor is fitted in (a fish above a tank bottom that lies beyond the cube): training's
    centring finds no points in the floor band above the plane it fitted, which is the body's own. The proposal stays at its
    own centre for the verifier, as crop_at crops it, instead of being dropped."""
    k = Intrinsics(600.0, 600.0, 64.0, 64.0, 128, 128)
    d = np.full((128, 128), 400.0, np.float32)  # the bottom, 164 mm beyond the body: outside the cube's depth range
    v, u = np.mgrid[0:128, 0:128]
    d[(u - 64) ** 2 + (v - 64) ** 2 < 40**2] = 236.0  # the body's flat back fills the 50 mm cube's ball
    est = SimpleNamespace(cube_mm=50.0, cfg=SimpleNamespace(gate_mm=0.0), floor=(3.0, 200.0), refine=None)
    est.refine = lambda d, k, c: PoseEstimator.refine(est, d, k, c)
    at = np.array([0.0, 0.0, 240.0])
    assert est.refine(d, k, at) is None  # training's centring: nothing in the band above the body's own plane
    got = PoseEstimator.refined(est, d, k, [Proposal(at, "heatmap", 0.6), Proposal(at + [3, 0, 0], "geometric", 0.5)])
    assert len(got) == 1 and (got[0][0] == at).all() and got[0][1].source == "heatmap+geometric"


def test_symmetric_views_are_the_flips_and_transposes_training_augments_with():
    """8 views: the square's 8 symmetries (the oracle: numpy's rot90 of the image and of its mirror image), the input
    itself first; 4: it, left-right, upside down and both; 2: it and left-right."""
    from train.verifier import symmetric_views

    x = torch.from_numpy(np.random.default_rng(0).normal(size=(3, 2, 6, 6)).astype(np.float32))
    got = symmetric_views(x, 8).reshape(8, 3, 2, 6, 6).numpy()
    want = [np.rot90(a, r, axes=(-2, -1)) for a in (x.numpy(), x.numpy()[..., ::-1]) for r in range(4)]
    assert sorted(g.tobytes() for g in got) == sorted(np.ascontiguousarray(w).tobytes() for w in want)
    np.testing.assert_array_equal(got[0], x.numpy())
    np.testing.assert_array_equal(symmetric_views(x, 4).reshape(4, 3, 2, 6, 6).numpy(), got[:4])
    np.testing.assert_array_equal(symmetric_views(x, 2).reshape(2, 3, 2, 6, 6)[1].numpy(), x.numpy()[..., ::-1])


def test_a_verifier_of_several_views_is_the_mean_probability_of_its_views(trained: Verifier):
    """views=4: each centre's probability is the mean of the network's on the cube's four flips (the oracle: torch on each
    flipped input), through ONNX Runtime; views=1 is the network's alone. Views a view cannot have are refused."""
    from dataclasses import replace

    d, c = scene(np.random.default_rng(7), True)
    centres = [c, c + np.array([60.0, 0.0, 0.0]), c + np.array([0.0, -45.0, 10.0])]
    x = torch.from_numpy(np.stack([verifier_input(d, SMALL, p, trained.cfg) for p in centres]))
    with torch.no_grad():
        each = [torch.sigmoid(trained.model(v)).double().numpy() for v in (x, x.flip(-1), x.flip(-2), x.flip(-1).flip(-2))]
    four = Verifier(replace(trained.cfg, views=4), trained.model)
    np.testing.assert_allclose(four.probabilities(d, SMALL, centres), np.mean(each, 0), atol=1e-6)
    np.testing.assert_allclose(trained.probabilities(d, SMALL, centres), each[0], atol=1e-6)
    assert np.abs(np.mean(each, 0) - each[0]).max() > 1e-4  # the views differ, so the test can fail
    with pytest.raises(ValueError, match="views=3: expected 1, 2, 4 or 8"):
        replace(trained.cfg, views=3)
    with pytest.raises(ValueError, match="views=4: expected 1, 2 .a front view"):
        VerifierConfig(view="front", views=4)
