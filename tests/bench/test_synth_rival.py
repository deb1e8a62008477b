"""The bare-pyrender rival of bench.synth draws what our samples draw: the object as well as the arenas."""

from __future__ import annotations

import numpy as np
import pytest

from bench.synth import _rival_worker, check_draws_object


def test_the_rival_draws_the_object_and_a_rival_that_does_not_is_refused() -> None:
    assert _rival_worker(("mouse", 4, 0)) > 0  # raises when its frame without the arenas is empty
    with pytest.raises(RuntimeError, match="not in its camera's view"):
        check_draws_object(np.zeros((4, 4), np.float32))
