"""A short rendered recording with ground truth: one scene (floor, walls), the object walking
straight ahead with a swinging heading, optionally absent for a stretch of frames.

The input of ``make track`` and of the tracker's tests; synth's full-frame samples are independent
draws (a new scene each), not a recording. Renders with synth's own scene, camera and noise model.
``python -m infer.readers.synthetic OUT --object mouse --frames 60 --formats npy,png``.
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
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--absent", default="", help="A,B: the object is out of view for frames A <= t < B")
    ap.add_argument("--formats", default="npy,png")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    absent = tuple(int(v) for v in args.absent.split(",")) if args.absent else None
    rec = render_sequence(args.object, args.frames, args.seed, absent, package_dirs=tuple(args.package_dir))
    for path in write_formats(rec, args.out, args.formats.split(",")):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
