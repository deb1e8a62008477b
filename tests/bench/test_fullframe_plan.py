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


def test_each_object_gets_one_continuous_recording_in_a_single_shard() -> None:
    from bench.fullframe import RECORDING_FRAMES

    for obj, camera in (("mouse", "frames.cameras=[primesense]"), ("hand", "frames.cameras=[realsense-d435-640x480]")):
        rec = next(s for s in plan(obj, "small", Path("d"), Path("r"), 2, 500) if s.name == f"{obj}: synth recording")
        assert camera in rec.argv and f"shard_size={RECORDING_FRAMES}" in rec.argv and f"sequence.frames={RECORDING_FRAMES}" in rec.argv
        assert rec.argv[rec.argv.index("--out") + 1] == str(Path("d") / obj / "recording")
    mouse = next(s for s in plan("mouse", "small", Path("d"), Path("r"), 2, 500) if s.name == "mouse: synth recording")
    assert not any(m in a for a in mouse.argv for m in MAZES)  # the arena kinds it trained on


def test_each_run_s_second_look_is_chosen_after_its_re_centring_on_frames_no_network_trained_on() -> None:
    """The second look's records run the whole pipeline, re-centring included, so its choice comes after the rule's;
    it is chosen on detect_val and recentre_val, never on detect_train (the detector's and the verifier's data)."""
    for obj in ("mouse", "fish", "hand"):
        steps = plan(obj, "small", Path("d"), Path("r"), 2, 500)
        names = [s.name for s in steps]
        for m in ("para", "seq"):
            look = steps[names.index(f"{obj}: choose {m}'s second look")]
            assert names.index(f"{obj}: choose {m}'s re-centring") < names.index(look.name)
            assert look.argv[:3] == ["-m", "infer", "provisional"]
            assert look.argv[look.argv.index("--run") + 1] == str(Path("r") / obj / f"{m}-fast")
            split = look.argv[look.argv.index("--split") + 1:]
            assert split == [str(Path("d") / obj / "detect_val"), str(Path("d") / obj / "recentre_val")]
