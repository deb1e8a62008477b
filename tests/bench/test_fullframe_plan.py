"""bench.fullframe's plan: the learned detection is trained after the pose run it verifies, and the
mouse's detection data holds out the maze arenas its held-out test is made of."""

from __future__ import annotations

from pathlib import Path

from bench.fullframe import MAZES, plan


def test_detection_steps_follow_para_and_hold_out_the_mazes() -> None:
    steps = plan("mouse", "small", Path("d"), Path("r"), 2, 1000)
    names = [s.name for s in steps]
    assert names.index("mouse: train para") < names.index("mouse: train verifier")
    assert names.index("mouse: train detector") < names.index("mouse: train verifier")
    for s in steps:
        if s.name in ("mouse: synth detect_train", "mouse: synth detect_val"):
            kinds = next(a for a in s.argv if a.startswith("arena.kinds="))
            assert not any(m in kinds for m in MAZES), kinds
    verifier = steps[names.index("mouse: train verifier")].argv
    assert verifier[verifier.index("--run") + 1] == str(Path("r") / "mouse" / "para-fast")
    assert verifier[verifier.index("--detector") + 1] == str(Path("r") / "mouse" / "detector-fast")
    fish = [s for s in plan("fish", "small", Path("d"), Path("r"), 2, 500) if "detect" in s.name or "verifier" in s.name]
    assert len(fish) == 4 and not any(a.startswith("arena.kinds=") for s in fish for a in s.argv)
