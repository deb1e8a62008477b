"""The re-centring rule's arithmetic and its file in a run folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from infer import recentring
from infer.recentring import TRAINING, Recentring
from skeletons.config import ConfigError


def test_the_crop_centre_moves_the_pull_s_share_of_the_way_to_the_refined_centre() -> None:
    c, r = np.array([0.0, 10.0, 600.0]), np.array([40.0, -10.0, 580.0])
    assert np.allclose(Recentring(1, 0.5).centre(c, r), [20.0, 0.0, 590.0])
    assert np.allclose(TRAINING.centre(c, r), r)
    assert np.allclose(Recentring(1, 0.0).centre(c, r), c)
    assert np.allclose(Recentring(2, 0.5).centre(c, None), c)  # no object points around the estimate


def test_a_run_without_the_file_keeps_training_s_rule_and_a_written_one_is_read_back(tmp_path: Path) -> None:
    assert recentring.read(tmp_path) == TRAINING
    (tmp_path / recentring.FILE).write_text(json.dumps({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 0.5}}))
    assert recentring.read(tmp_path) == Recentring(1, 0.5) and recentring.read(tmp_path).passes == 1  # a file from before passes
    (tmp_path / recentring.FILE).write_text(json.dumps({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 0.5, "passes": 3}}))
    assert recentring.read(tmp_path) == Recentring(1, 0.5, 3)


def test_a_frame_stops_at_the_first_pass_whose_crop_moved_less_than_the_settle_share() -> None:
    errors = np.array([[9.0, 5.0, 4.0], [9.0, 5.0, 4.0], [9.0, 5.0, 4.0]])
    moves = np.array([[0.01, 0.3, 0.3], [0.3, 0.01, 0.3], [0.3, 0.3, 0.3]])  # settles at pass 1, pass 2, never
    e, used = recentring.settled(errors, moves, 3, 0.02)
    assert used.tolist() == [1, 2, 3] and e.tolist() == [9.0, 5.0, 4.0]
    e, used = recentring.settled(errors, moves, 2, 0.02)  # at most 2
    assert used.tolist() == [1, 2, 2] and e.tolist() == [9.0, 5.0, 5.0]
    assert recentring.settled(errors, moves, 3, 0.0)[1].tolist() == [3, 3, 3]  # no settle: every pass


def test_more_passes_are_worth_them_only_where_they_lower_the_mean_by_the_gain_and_beyond_its_standard_error() -> None:
    base = np.array([10.0, 12.0, 8.0, 11.0])
    assert recentring.worth(base - 0.5, base)  # 5% lower on every frame: no spread at all
    assert not recentring.worth(base - 0.05, base)  # 0.5%: under the gain
    swing = base - np.array([3.0, -2.0, 2.5, -1.5])  # 5% lower on the mean, but frames move either way
    d = base - swing
    assert d.mean() < d.std(ddof=1) / 2 and not recentring.worth(swing, base)  # ... by less than its standard error
    assert recentring.worth(swing, base, z=0.0)  # the gain alone would take it
    assert not recentring.worth(base[:1] - 5, base[:1])  # one frame tells nothing


def test_the_run_s_rule_is_the_fewest_passes_unless_more_are_worth_them_over_every_candidate() -> None:
    """A 2nd pass 4.8% better than the best single pass is worth it, a 3rd 0.7% better than that is not."""
    rng = np.random.default_rng(0)
    frames = 400 + rng.normal(0, 0.05, 400)  # the same frames' base error, a little spread
    errors = np.stack([np.stack([frames * f for f in row], -1) for row in
                       ((1.10, 1.12, 1.13), (1.05, 1.00, 0.993), (1.06, 1.05, 1.04))], 1) / 100  # (F, C=3, P=3)
    assert recentring.run_rule(errors) == (1, 2)  # candidate 1: 2 passes (4.8% under the best single pass), not its 3rd
    assert recentring.run_rule(errors, gain=0.005) == (1, 3)  # a 0.5% gain takes the 3rd
    noisy = errors.copy()
    noisy[:, 1, 1] += np.where(np.arange(400) % 2, 6.0, -6.0)  # the 2nd pass 0.2 mm better on the mean, its SE 0.3 mm
    assert recentring.run_rule(noisy) == (1, 3)  # not worth its pass; the 3rd, 0.23 mm better everywhere, is


def test_the_fewest_passes_within_the_gain_of_the_lowest_mean_are_chosen() -> None:
    means, used = np.array([25.7, 23.30, 23.45, 23.6]), np.array([1.0, 3.0, 1.14, 1.05])
    assert recentring.choose(means, used) == 2  # 23.45 is within 1% of 23.30 and uses 1.14 passes; 23.6 is not
    assert recentring.choose(means, used, gain=0.0) == 1
    assert recentring.choose(np.array([10.0, 10.0]), np.array([2.0, 2.0])) == 0  # a tie: the first


def test_calibrate_weighs_each_rule_at_each_number_of_passes_and_settles_only_with_several() -> None:
    opts = recentring.options()
    assert len(opts) == len(recentring.CANDIDATES) * (1 + (recentring.MAX_PASSES - 1) * (1 + len(recentring.SETTLES)))
    assert all(o.settle == 0 for o in opts if o.passes == 1) and len(set(opts)) == len(opts)
    assert Recentring(1, 0.5, 3, 0.04).label == "1 step, pull 0.5, up to 3 passes, settled under 0.04 cube"


@pytest.mark.parametrize("raw, err, match", [
    ({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 1.5}}, ConfigError, r"recentre\.json: pull=1\.5: expected a value less than"),
    ({"format": recentring.FORMAT, "chosen": {"iters": 1, "pul": 0.5}}, ConfigError, r"unknown key 'pul'"),
    ({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 0.5, "passes": 0}}, ConfigError,
     r"recentre\.json: passes=0: expected a value greater than 0"),
    ({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 0.5, "passes": 4}}, ConfigError,
     r"recentre\.json: passes=4: expected a value less than"),
    ({"format": "other/1", "chosen": {}}, ValueError, r"recentre\.json: format 'other/1', expected 'deep-l2s-recentre/1'"),
])
def test_a_bad_file_is_a_one_line_error_naming_it(tmp_path: Path, raw: dict, err: type, match: str) -> None:
    (tmp_path / recentring.FILE).write_text(json.dumps(raw))
    with pytest.raises(err, match=match):
        recentring.read(tmp_path)


def test_starts_no_verifier_vouched_for_take_the_rough_rule_only_where_the_run_s_was_chosen_on_vouched_ones(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from infer.detect import Detection
    from infer.estimator import PoseEstimator

    main, rough = Recentring(1, 0.5, 2), Recentring(2, 1.0, 3, 0.02)
    (tmp_path / recentring.FILE).write_text(json.dumps({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 0.5, "passes": 2}}))
    assert recentring.read(tmp_path, rough=True) == main and not recentring.read_rules(tmp_path)[2]  # a file from before
    (tmp_path / recentring.FILE).write_text(json.dumps({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 0.5, "passes": 2},
                                                        "rough": {"iters": 2, "pull": 1.0, "passes": 3, "settle": 0.02}, "starts": "vouched"}))
    assert recentring.read(tmp_path) == main and recentring.read(tmp_path, rough=True) == rough and recentring.read_rules(tmp_path)[2]
    est = SimpleNamespace(recentring=main, rough=rough, vouched_starts=True)
    centre = np.array([0.0, 0.0, 700.0])
    assert PoseEstimator.rule_for(est, Detection(centre, vouched=True)) == main
    assert PoseEstimator.rule_for(est, Detection(centre)) == rough  # a geometric blob
    assert PoseEstimator.rule_for(est, Detection(centre), given=True) == main  # a centre the caller knows
    est.vouched_starts = False  # chosen on the estimator's own unverified detections: they are what it fits
    assert PoseEstimator.rule_for(est, Detection(centre)) == main
