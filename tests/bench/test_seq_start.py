"""bench.seq_start moves a pose state from one crop's frame to another's without moving the pose."""

from __future__ import annotations

import numpy as np
import torch

from bench.seq_start import moved
from skeletons.kinematics import Tree, compose
from skeletons.lie import exp, transform_points
from train.preprocess import denormalize_joints


def test_a_moved_state_puts_every_keypoint_where_it_was_in_millimetres() -> None:
    """The hand's tree (root, five fingers): keypoints of the state in the crop at ``before`` and of the
    moved state in the crop at ``now``, each denormalised by its own centre, agree to float precision."""
    parents = [-1, 0, 0, 0, 3, 4, 5, 0, 7, 8, 9]
    tree, cube = Tree.from_parents(parents), 180.0
    gen = torch.Generator().manual_seed(0)
    home = torch.randn(len(parents), 3, generator=gen, dtype=torch.float64) * 0.3
    state = exp(torch.randn(1, len(parents), 6, generator=gen, dtype=torch.float64) * 0.3)
    before, now = np.array([12.0, -30.0, 640.0]), np.array([-25.0, 8.0, 610.0])
    kp_before = transform_points(compose(state, tree), home).numpy()
    kp_now = transform_points(compose(moved(state, before, now, cube), tree), home).numpy()
    np.testing.assert_allclose(denormalize_joints(kp_now, now[None], cube), denormalize_joints(kp_before, before[None], cube), atol=1e-9)
    assert np.abs(kp_now - kp_before).max() > 0.1  # in cube units the pose did move (the crops differ)
