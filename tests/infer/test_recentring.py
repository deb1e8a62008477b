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


def test_one_more_pass_is_taken_only_where_it_lowers_the_mean_by_more_than_the_gain() -> None:
    assert recentring.fewest_passes(np.array([8.63, 8.40, 8.25])) == 3  # each lowers it by 1.8-2.7%
    assert recentring.fewest_passes(np.array([3.33, 3.29, 3.38])) == 2  # 1.2%, then higher
    assert recentring.fewest_passes(np.array([23.50, 23.83, 23.52])) == 1
    assert recentring.fewest_passes(np.array([10.0, 9.95, 9.5])) == 3  # measured against the best so far, not the last
    assert recentring.fewest_passes(np.array([10.0, 9.95, 9.92])) == 1  # 0.5% and 0.8%: not worth a pass each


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
