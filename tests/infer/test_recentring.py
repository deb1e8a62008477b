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
    assert recentring.read(tmp_path) == Recentring(1, 0.5)


@pytest.mark.parametrize("raw, err, match", [
    ({"format": recentring.FORMAT, "chosen": {"iters": 1, "pull": 1.5}}, ConfigError, r"recentre\.json: pull=1\.5: expected a value less than"),
    ({"format": recentring.FORMAT, "chosen": {"iters": 1, "pul": 0.5}}, ConfigError, r"unknown key 'pul'"),
    ({"format": "other/1", "chosen": {}}, ValueError, r"recentre\.json: format 'other/1', expected 'deep-l2s-recentre/1'"),
])
def test_a_bad_file_is_a_one_line_error_naming_it(tmp_path: Path, raw: dict, err: type, match: str) -> None:
    (tmp_path / recentring.FILE).write_text(json.dumps(raw))
    with pytest.raises(err, match=match):
        recentring.read(tmp_path)
