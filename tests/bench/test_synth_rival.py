"""The bare-pyrender rival of bench.synth draws what our samples draw: the object as well as the arenas."""

from __future__ import annotations

import numpy as np
import pytest

from bench.synth import _rival_worker, check_draws_object


def test_the_rival_draws_the_object_and_a_rival_that_does_not_is_refused() -> None:
    assert _rival_worker(("mouse", 4, 0)) > 0  # raises when its frames lack the object

    class Mesh:
        is_visible = True

    class Node:
        mesh = Mesh()

    arena = Node()
    with pytest.raises(RuntimeError, match="not in its camera's view"):
        check_draws_object(None, [arena, None], lambda: np.zeros((4, 4)))
    check_draws_object(None, [arena], lambda: np.ones((4, 4)) * (not arena.mesh.is_visible))  # drawn with the arena hidden
    assert arena.mesh.is_visible  # shown again afterwards
