"""Sequences: smooth motion, one arena and camera each, stretches without the object, own split;
and ``python -m synth render`` saying when samples hold almost no object."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import skeletons
from synth.__main__ import main
from synth.arenas import STATUS
from synth.generate import Job, generate
from synth.render import SampleMaker
from synth.settings import settings_for
from synth.shards import Split

FRAMES = 16


@pytest.fixture(scope="module", params=["mouse", "fish"])
def split(request, tmp_path_factory) -> tuple[Split, float]:
    obj = request.param
    skel = skeletons.load(obj)
    cams = (["frames.cameras=[kinect2]"] if obj == "mouse" else  # the fish's light-field view, at a quarter of its pixels
            ["camera.width=256", "camera.height=256", "camera.cx=128", "camera.cy=128", "camera.fx=600", "camera.fy=600"])
    s = settings_for(skel, ["crop_px=32", f"sequence.frames={FRAMES}", f"shard_size={FRAMES}", "sequence.absent=0.5", *cams])
    out = tmp_path_factory.mktemp(obj) / "sequences"
    generate(Job(obj, s, "sequences", 3 * FRAMES, out), workers=1, progress=False)
    body = SampleMaker(skel, s).body * 1000  # mm
    return Split(out), body


def test_each_sequence_keeps_its_arena_and_camera_and_counts_its_frames(split) -> None:
    sp, _ = split
    b = sp.batch(np.arange(len(sp)), keys=("sequence", "frame", "arena", "camera", "frame_intrinsics"))
    ids = np.unique(b["sequence"])
    assert len(ids) == 3 and "full" in sp.keys
    for sid in ids:
        sel = b["sequence"] == sid
        assert list(b["frame"][sel]) == list(range(FRAMES))
        for key in ("arena", "camera", "frame_intrinsics"):
            assert (b[key][sel] == b[key][sel][0]).all(), key


def test_keypoints_move_smoothly(split) -> None:
    """Second differences (acceleration per frame^2) of every keypoint stay under a fifth of a body
    length, and the object never jumps more than half a body length between frames."""
    sp, body = split
    b = sp.batch(np.arange(len(sp)), keys=("sequence", "keypoints", "present"))
    for sid in np.unique(b["sequence"]):
        kp = b["keypoints"][b["sequence"] == sid]  # NaN where absent
        acc = np.linalg.norm(kp[2:] - 2 * kp[1:-1] + kp[:-2], axis=-1)
        vel = np.linalg.norm(kp[1:] - kp[:-1], axis=-1)
        assert np.nanmax(acc) < 0.2 * body and np.nanmax(vel) < 0.5 * body


def test_absent_stretches_are_labelled_and_empty(split) -> None:
    sp, _ = split
    b = sp.batch(np.arange(len(sp)), keys=("present", "status", "keypoints", "object_px", "sequence"))
    gone = b["present"] == 0
    assert gone.any() and (~gone).any()
    assert (b["status"][gone] == STATUS["absent"]).all() and (b["object_px"][gone] == 0).all()
    assert np.isnan(b["keypoints"][gone]).all() and np.isfinite(b["keypoints"][~gone]).all()
    for sid in np.unique(b["sequence"]):  # one contiguous stretch at most
        g = gone[b["sequence"] == sid].astype(int)
        assert np.count_nonzero(np.diff(g) == 1) <= 1


def test_render_says_when_samples_hold_almost_no_object(tmp_path: Path, capsys) -> None:
    base = ["render", "mouse", "--n", "2", "--quiet", "crop_px=32", "background.kind=none"]
    assert main([*base, "--out", str(tmp_path / "near")]) == 0
    assert "almost no object" not in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "far"), "camera.distance=[4.2, 4.4]"]) == 0  # beyond the 4 m range
    assert "2 of 2 samples hold almost no object" in capsys.readouterr().err


def test_a_hand_turns_within_the_training_prior_however_long_the_sequence() -> None:
    """Every frame's rotation, taken apart by scipy into the prior's roll and turns, lies in the ranges
    training draws from (``placement``) over 20 s; the motion between frames stays smooth."""
    from scipy.spatial.transform import Rotation

    from synth.sampling import _FACING
    from synth.sequence import hand_sequence

    skel = skeletons.load("hand")
    s = settings_for(skel, ["crop_px=32"])
    maker = SampleMaker(skel, s)
    p = s.placement
    for seed in range(2):
        frames = hand_sequence(np.random.default_rng(seed), maker, maker.sensors[0], "room", 600, (0, 0))
        rots = np.stack([f.posed.draw.rotation for f in frames])
        back = np.diag([-1.0, 1.0, -1.0])  # the flip's half turn about y, if the sequence shows the back
        for fl in (np.eye(3), back):  # palm or back to the camera: one of them for the whole sequence
            tx, ty, roll = Rotation.from_matrix(rots @ fl.T @ _FACING.T).as_euler("xyz", degrees=True).T
            if np.abs(roll).max() <= p.roll / 2 + 1e-6 and max(np.abs(tx).max(), np.abs(ty).max()) <= p.turn + 1e-6:
                break
        else:
            raise AssertionError(f"seed {seed}: roll up to {np.abs(roll).max():.0f} deg, turns up to "
                                 f"{max(np.abs(tx).max(), np.abs(ty).max()):.0f}; the prior: {p.roll / 2}, {p.turn}")
        step = np.degrees(np.linalg.norm(Rotation.from_matrix(rots[1:] @ rots[:-1].transpose(0, 2, 1)).as_rotvec(), axis=1))
        assert step.max() < 10, step.max()  # degrees per frame at 30 fps
