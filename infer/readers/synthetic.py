"""A short recording with ground truth, written in the readers' formats: one synth sequence (a lab
arena, the object walking, turning, rearing, leaving for a stretch; the input of ``make track``), a
sequence of a rendered sequences split (``--from-split``), or a controlled walk (straight ahead,
heading swinging, absent for given frames: the tracker's tests, and skeletons without an arena).
``python -m infer.readers.synthetic OUT --object mouse --frames 150 --formats npy,bag``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from synth.camera import Intrinsics

FAR_AWAY = np.array([100.0, 0.0, 0.0])  # metres: an absent object is moved out of view


@dataclass
class SyntheticRecording:
    """frames (N, H, W) uint16 mm; keypoints (N, T, 3) mm, NaN where the object is absent."""

    frames: np.ndarray
    keypoints: np.ndarray
    timestamps: np.ndarray
    intrinsics: Intrinsics
    present: np.ndarray


def render_sequence(obj: str = "mouse", n: int = 60, seed: int = 0, absent: tuple[int, int] | None = None,
                    length_m: float = 0.25, wiggle_deg: float = 10.0, fps: float = 30.0,
                    overrides: Sequence[str] = (), package_dirs: tuple[str, ...] = ()) -> SyntheticRecording:
    """Render ``n`` frames of ``obj`` walking ``length_m`` straight ahead through the middle of its
    distance range, its heading swinging +-``wiggle_deg``, walls beyond its path; frames
    ``absent[0] <= t < absent[1]`` show the scene without it. ``overrides``: synth's ``key=value``
    settings (``placement.yaw=90`` for the headings of the tests' tiny model)."""
    import skeletons
    from synth.background import floor_and_walls
    from synth.noise import apply_noise
    from synth.render import SampleMaker, frame_intrinsics, to_mm16
    from synth.sampling import sample_draw
    from synth.settings import settings_for

    skel = skeletons.load(obj, package_dirs=package_dirs)
    settings = settings_for(skel, list(overrides))
    maker = SampleMaker(skel, settings)
    k = frame_intrinsics(settings)
    rng = np.random.default_rng(seed)
    draw = sample_draw(rng, skel, settings, k)
    draw = replace(draw, target=np.array([0.0, 0.0, float(np.mean(settings.camera.distance))]))
    first = maker.pose([draw])[0]
    up = first.root[:3, 2]
    ahead = first.keypoints[0] - first.keypoints[-1]
    ahead -= (ahead @ up) * up
    ahead /= np.linalg.norm(ahead)
    verts0 = maker.scene.object_vertices(maker.scene.object_matrices(first.links, draw.scale))
    bg = settings.background
    shapes = {}
    if bg.kind in ("cage", "tank", "arena"):  # a plain floor and walls for every top-view kind
        walls = replace(bg, walls=1.0, wall_distance=(length_m / 2 + 0.08, length_m / 2 + 0.12))
        shapes = floor_and_walls(rng, walls, draw.target, up, float((verts0 @ up).min()) - bg.floor_gap[0])
    frames, kps, present = [], [], np.ones(n, bool)
    for t in range(n):
        s = t / max(n - 1, 1)
        where = draw.target + (s - 0.5) * length_m * ahead
        turn = Rotation.from_rotvec(up * np.radians(wiggle_deg) * np.sin(2 * np.pi * 1.5 * s)).as_matrix()
        p = maker.pose([replace(draw, target=where, rotation=turn @ draw.rotation)])[0]
        verts = maker.scene.object_vertices(maker.scene.object_matrices(p.links, draw.scale))
        if absent is not None and absent[0] <= t < absent[1]:
            verts, present[t] = verts + FAR_AWAY, False
        depth = maker.scene.render(k, verts, shapes, max(0.02, where[2] - 1.0), where[2] + 3.0)
        frames.append(to_mm16(apply_noise(depth, k, settings.noise, rng, 1.0)))
        kps.append(np.where(present[t], 1000.0 * p.keypoints, np.nan))
    return SyntheticRecording(np.stack(frames), np.stack(kps).astype(np.float32), np.arange(n) / fps, k, present)


def lab_sequence(obj: str, n: int, seed: int = 0, package_dirs: tuple[str, ...] = ()) -> SyntheticRecording | None:
    """``n`` frames of one synth sequence (synth.sequence: a lab arena, the object walking, turning,
    leaving for a stretch), or None when the skeleton's settings have no arena to move in."""
    import skeletons
    from synth.render import SampleMaker
    from synth.sequence import sequences
    from synth.settings import settings_for

    skel = skeletons.load(obj, package_dirs=package_dirs)
    settings = settings_for(skel, [f"sequence.frames={n}", "sequence.absent=1.0"])
    if settings.background.kind != "arena":
        return None
    samples = sequences(SampleMaker(skel, settings), np.random.default_rng(seed), n)
    b = {k: np.stack([x[k] for x in samples]) for k in ("full", "keypoints", "present", "frame_intrinsics")}
    return SyntheticRecording(b["full"], b["keypoints"].astype(np.float32), np.arange(n) / settings.sequence.fps,
                              Intrinsics.from_array(b["frame_intrinsics"][0]), b["present"].astype(bool))


def from_split(folder: Path, sequence: int = 0) -> SyntheticRecording:
    """Sequence number ``sequence`` of a synth split rendered with ``sequence.frames=N`` (an arena, the
    object walking, turning, rearing, leaving for a stretch) as a recording with its ground truth."""
    from synth.shards import Split

    split = Split(folder)
    if "sequence" not in split.keys:
        raise ValueError(f"{folder}: not a sequences split; render one with python -m synth ... sequence.frames=N")
    ids = split.batch(np.arange(len(split)), keys=("sequence",))["sequence"]
    wanted = np.unique(ids)
    if not 0 <= sequence < len(wanted):
        raise ValueError(f"{folder}: sequence {sequence}: the split has sequences 0..{len(wanted) - 1}")
    idx = np.flatnonzero(ids == wanted[sequence])
    frames = [split[int(i)] for i in idx]  # a sequence lies in one shard; shards may differ in frame size
    b = {k: np.stack([f[k] for f in frames]) for k in ("full", "keypoints", "present", "frame_intrinsics")}
    fps = float(split.manifest["settings"]["sequence"]["fps"])
    return SyntheticRecording(b["full"], b["keypoints"].astype(np.float32), np.arange(len(idx)) / fps,
                              Intrinsics.from_array(b["frame_intrinsics"][0]), b["present"].astype(bool))


def write_formats(rec: SyntheticRecording, out: Path, formats: Sequence[str]) -> list[Path]:
    """Write ``rec`` in each format (npy, npz, png, tiff, dat, ffv1, bag) under ``out``; the ground
    truth beside them as ``truth.npz``, the intrinsics as ``intrinsics.txt`` (fx,fy,cx,cy)."""
    from infer.readers.bag import write_bag
    from infer.readers.frames import write_frames
    from infer.readers.raw import write_raw
    from infer.readers.stack import write_stack
    from infer.readers.video import write_video

    out.mkdir(parents=True, exist_ok=True)
    writers = {"npy": lambda: write_stack(out / "recording.npy", rec.frames),
               "npz": lambda: write_stack(out / "recording.npz", rec.frames),
               "png": lambda: write_frames(out / "png", rec.frames, rec.timestamps, "png"),
               "tiff": lambda: write_frames(out / "tiff", rec.frames, rec.timestamps, "tiff"),
               "dat": lambda: write_raw(out / "recording.dat", rec.frames, rec.timestamps),
               "ffv1": lambda: write_video(out / "recording.mkv", rec.frames),
               "bag": lambda: write_bag(out / "recording.bag", rec.frames, rec.intrinsics, rec.timestamps)}
    unknown = [f for f in formats if f not in writers]
    if unknown:
        raise ValueError(f"formats: unknown {unknown}; expected some of {', '.join(writers)}")
    np.savez(out / "truth.npz", keypoints=rec.keypoints, present=rec.present, timestamps=rec.timestamps,
             intrinsics=rec.intrinsics.as_array())
    k = rec.intrinsics
    (out / "intrinsics.txt").write_text(f"{k.fx},{k.fy},{k.cx},{k.cy}\n")  # for --intrinsics
    return [writers[f]() for f in formats]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m infer.readers.synthetic", description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--object", default="mouse", help="mouse, fish, hand or a URDF")
    ap.add_argument("--package-dir", action="append", default=[], help="folder holding the URDF's package:// packages")
    ap.add_argument("--from-split", type=Path, help="a synth sequences split: write its first sequence")
    ap.add_argument("--walk", action="store_true", help="the controlled walk even when the skeleton has an arena")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--absent", default="", help="the walk: the object is out of view for frames A <= t < B (A,B)")
    ap.add_argument("--formats", default="npy,png")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    absent = tuple(int(v) for v in args.absent.split(",")) if args.absent else None
    if args.from_split:
        rec = from_split(args.from_split)
    else:
        rec = None if args.walk else lab_sequence(args.object, args.frames, args.seed, tuple(args.package_dir))
        if rec is None:  # no arena (a custom URDF without one): the controlled walk
            rec = render_sequence(args.object, args.frames, args.seed, absent, package_dirs=tuple(args.package_dir))
    for path in write_formats(rec, args.out, args.formats.split(",")):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
