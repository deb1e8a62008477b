"""The second look at refused frames (infer.provisional): its choice against hand-computed costs, its file, and
PoseEstimator's use of it (a provisional detection only where asked, kept only where the pose fits)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from infer import provisional
from infer.estimator import PoseEstimator
from infer.provisional import Provisional
from tests.infer.test_verify import SMALL, _Proposers


def _records(rows: list[tuple[bool, bool, bool, float, float, bool]]) -> dict[str, np.ndarray]:
    a = np.array(rows, dtype=np.float64)
    names = ("present", "found", "refused", "p", "fit", "right")
    return {n: a[:, j] if n in ("p", "fit") else a[:, j] > 0 for j, n in enumerate(names)}


# 10 frames the verifier found right; refused with a candidate: 3 right at 0.85 (fit 0.3), an empty frame at 0.75 (fit
# 0.5), a wrong object at 0.95 whose pose explains nothing (fit 0), an empty frame at 0.92 (fit 0.005); 2 empty frames
# without any candidate
ROWS = ([(True, True, False, 1.0, 0.0, True)] * 10 + [(True, False, True, 0.85, 0.3, True)] * 3
        + [(False, False, True, 0.75, 0.5, False), (True, False, True, 0.95, 0.0, False), (False, False, True, 0.92, 0.005, False)]
        + [(False, False, False, 0.0, 0.0, False)] * 2)


def test_the_least_cost_pair_takes_the_right_refused_frames_and_ties_go_to_the_stricter_pair() -> None:
    """By hand: none taken, 4 misses (the 3 right frames and the wrong object's), cost 4. Above 0.75 and with a fit
    over 0.005 only the 3 right frames are taken: cost 1 (the wrong object's frame stays a miss), at 0.8 with fits
    0.01-0.1 alike (0.9 leaves them): the stricter, 0.1. Without the fit, at 0.8: the wrong object and the empty frame at
    0.92 too, 1 + 5 x 2 = 11; at 0.7 with a fit of 0.1: the empty frame at 0.75 too, 1 + 5 = 6."""
    r = _records(ROWS)
    assert provisional.cost(r, None) == {"right": 10, "reported": 0, "wrong": 0, "cost": 4}
    assert provisional.cost(r, Provisional(0.8, 0.0)) == {"right": 13, "reported": 1, "wrong": 1, "cost": 11}
    assert provisional.cost(r, Provisional(0.7, 0.1))["cost"] == 6
    pair, table = provisional.choose(r)
    assert pair == Provisional(0.8, 0.1)
    assert len(table) == 1 + len(provisional.THRESHOLDS) * len(provisional.MIN_FITS)
    assert {(row["threshold"], row["min_fit"]) for row in table if row["cost"] == 1} == {(0.8, c) for c in (0.01, 0.02, 0.05, 0.1)}


def test_no_pair_where_taking_refused_frames_costs_more_or_nothing_is_gained() -> None:
    """Refused candidates that are all empty frames or wrong objects: taking none is the choice."""
    r = _records(ROWS[:10] + ROWS[13:])
    assert provisional.choose(r)[0] is None


def test_the_file_round_trips_and_a_foreign_one_is_refused_naming_it(tmp_path: Path) -> None:
    r = _records(ROWS)
    pair, table = provisional.choose(r)
    provisional.write(tmp_path, pair, table, [tmp_path / "detect_val"], len(ROWS))
    assert provisional.read(tmp_path) == pair
    provisional.write(tmp_path, None, table, [], 0)
    assert provisional.read(tmp_path) is None
    (tmp_path / provisional.FILE).write_text(json.dumps({"format": "other/1", "chosen": None}))
    with pytest.raises(ValueError, match=r"provisional\.json: format 'other/1', expected 'deep-l2s-provisional/1'"):
        provisional.read(tmp_path)
    assert provisional.read(tmp_path / "none") is None


@pytest.mark.parametrize("second_look, pair, prob, found", [
    (True, Provisional(0.8, 0.1), 0.85, True),  # refused at 0.85 (threshold 0.9), at or above the second threshold
    (True, Provisional(0.8, 0.1), 0.7, False),  # under it
    (False, Provisional(0.8, 0.1), 0.85, False),  # not asked for (the tracker's detection alone, re-centring's choice)
    (True, None, 0.85, False),  # the run has no pair
])
def test_a_refused_candidate_is_provisional_only_where_asked_and_above_the_second_threshold(second_look, pair, prob, found):
    """Peaks at x = 0 and 200 mm refused (0.3 and ``prob`` against 0.9), the rescue too (re-centred to 230: 0.5);
    the second look's candidate is the likeliest one, as proposed, with its probability, never vouched for."""
    est = _Proposers([0.0, 200.0], None, {0.0: 0.3, 200.0: prob, 230.0: 0.5}, {200.0: 230.0})
    est.target, est.provisional = SimpleNamespace(view="top"), pair
    got = est.verified(np.zeros((8, 8), np.float32), SMALL, None, second_look)
    assert got.found == found and got.provisional == found
    if found:
        assert got.center[0] == 200.0 and got.score == prob and not got.vouched
    else:
        assert "below the verifier's threshold" in got.reason


@pytest.mark.parametrize("fit, found", [(0.2, True), (0.1, True), (0.05, False)])
def test_a_provisional_estimate_stands_only_where_the_pose_fits(fit: float, found: bool) -> None:
    est = SimpleNamespace(provisional=Provisional(0.8, 0.1))
    kps = np.ones((5, 3))
    got = PoseEstimator.second_look(est, kps, np.zeros(3), 0.85, fit)
    assert got.found == found and got.fit == fit
    if found:
        assert got.confidence == 0.85 and (got.keypoints == 1).all()
    else:
        assert "(0.85)" in got.reason and f"fit {fit:.3f}, 0.1 wanted" in got.reason
