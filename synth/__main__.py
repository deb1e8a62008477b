"""Labelled synthetic depth data from URDF skeletons.

  python -m synth --object mouse --split train --n 1000 --out data/mouse/train [--workers 2] [key=value ...]
  python -m synth all --object mouse [--size small] [--train-set key=value]  every split (and sequences) into data/<object>/
  python -m synth preview DIR [--n 16] [--out PNG] [--full]  PNG grid with the projected skeleton (--full: the frames)
  python -m synth verify DIR                               check every shard against the manifest
  python -m synth render URDF [--n 16]                     any URDF: a small data set and a preview grid
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import skeletons
from synth.generate import Job, generate
from synth.preview import empty_samples, write_full_preview, write_preview
from synth.settings import settings_for
from synth.shards import DataError, verify

# Paper sizes (train / test) plus a validation split; "small" is for quick work on a laptop.
SIZES = {
    "full": {"mouse": (104096, 2000, 4125), "fish": (95104, 2000, 1820), "hand": (72757, 2000, 8252)},
    "table": {"mouse": (30000, 1000, 1000), "fish": (30000, 1000, 1000), "hand": (30000, 1000, 1000)},
    "small": {"mouse": (4000, 500, 500), "fish": (4000, 500, 500), "hand": (4000, 500, 500)},
}
CUSTOM = {"full": (60000, 2000, 2000), "table": (30000, 1000, 1000), "small": (4000, 500, 500)}  # any other URDF
FULL_FRAMES = {"full": 500, "table": 200, "small": 400}  # test_full: full frames for the detection path
# test_full in this many shards, each of one camera in turn (synth.render.SampleMaker.shard_sensor): a mouse's four cameras
# four shards each (its 100 frames in 2 shards of 50 had the PrimeSense and the 848 x 480 RealSense only)
FULL_SHARDS = 16
# test_full's labelled fractions, and each frame's empty view beside it (detection measured with a background too)
FULL_MIX = ["frames.absent=0.1", "frames.partial=0.1", "frames.touching=0.2", "frames.background=true"]
SEQUENCES = {"full": (16, 48), "table": (8, 48), "small": (4, 32)}  # sequences: (count, frames each)


def _shards(text: str) -> tuple[int, int]:
    lo, sep, hi = text.partition(":")
    if not sep or not lo.isdigit() or not hi.isdigit():
        raise argparse.ArgumentTypeError(f"--shards {text!r}: expected I:J, e.g. 0:10")
    return int(lo), int(hi)


def _positive(flag: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{flag} {text}: expected a positive number of samples" if flag == "--n"
                                             else f"{flag} {text}: expected a positive integer")
        return value
    return parse


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=_positive("--workers"), default=2, help="render processes (default 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--package-dir", action="append", default=[], help="folder holding package:// packages")
    p.add_argument("--allow-outside", action="store_true", help="accept meshes outside the URDF's folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("overrides", nargs="*", help="generator settings, e.g. crop_px=96 noise.model=none")


def _job(urdf: str, split: str, n: int, out: Path, args: argparse.Namespace, extra: Sequence[str] = ()) -> Job:
    skel = skeletons.load(urdf, package_dirs=tuple(args.package_dir), allow_outside=args.allow_outside)
    return Job(urdf, settings_for(skel, [*extra, *args.overrides]), split, n, out, args.seed,
               tuple(args.package_dir), args.allow_outside)


def cmd_generate(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m synth", description="Render one split.")
    ap.add_argument("--object", required=True, help="mouse, fish, hand or a path to a URDF")
    ap.add_argument("--split", default="train")
    ap.add_argument("--n", type=_positive("--n"), required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--shards", type=_shards, help="render only shards I:J (array jobs on several machines)")
    _common(ap)
    args = ap.parse_intermixed_args(argv)
    manifest = generate(_job(args.object, args.split, args.n, args.out, args), args.workers, args.shards, not args.quiet)
    left = sum(1 for s in manifest["shards"] if s["sha256"] is None)
    print(f"{args.out}: {manifest['num_samples']} samples in {len(manifest['shards'])} shards"
          + (f", {left} still to render" if left else ""))
    return 0


def plan_all(urdf: str, size: str, train_set: Sequence[str] = ()) -> list[tuple[str, int, list[str]]]:
    """(split, samples, its own settings) of ``synth all``: train, val, test, test_full and sequences, each with
    its shard size (from the sample count alone: the same bytes for any --workers); ``train_set`` only for train
    (for example frames.partial=0.1: bodies partly out of view to learn from, while the crop test split stays as it is)."""
    train, val, test = SIZES[size].get(urdf, CUSTOM[size])
    count, frames = SEQUENCES[size]
    out = []
    for split, n, extra in (("train", train, list(train_set)), ("val", val, []), ("test", test, []),
                            ("test_full", FULL_FRAMES[size], ["full_frame=true", *FULL_MIX]),
                            ("sequences", count * frames, [f"sequence.frames={frames}", f"shard_size={frames}"])):
        shard = -(-n // FULL_SHARDS) if split == "test_full" else min(1000, max(50, -(-n // 8)))
        out.append((split, n, [f"shard_size={shard}", *extra]))
    return out


def cmd_all(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m synth all", description="Render train, val, test and test_full.")
    ap.add_argument("--object", required=True, help="mouse, fish, hand or a path to a URDF (data/<robot name>/)")
    ap.add_argument("--size", default="full", choices=sorted(SIZES))
    ap.add_argument("--root", type=Path, default=Path("data"))
    ap.add_argument("--train-set", action="append", default=[], metavar="KEY=VALUE",
                    help="a generator setting for the train split alone, e.g. frames.partial=0.1 (repeatable)")
    _common(ap)
    args = ap.parse_intermixed_args(argv)
    name = skeletons.load(args.object, package_dirs=tuple(args.package_dir), allow_outside=args.allow_outside).name
    for split, n, extra in plan_all(args.object, args.size, args.train_set):
        out = args.root / name / split
        job = _job(args.object, split, n, out, args, extra)
        if split == "sequences" and job.settings.background.kind != "arena":
            print(f"{out}: skipped: sequences move in an arena, and {name} has background.kind="
                  f"{job.settings.background.kind} (set synth.background.kind: arena in its sidecar)")
            continue
        generate(job, args.workers, None, not args.quiet)
        write_preview(out, out / "preview.png")
        if split in ("test_full", "sequences"):
            write_full_preview(out, out / "preview_full.png")
        print(f"{out}: {n} samples, preview {out / 'preview.png'}")
    return 0


def cmd_preview(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m synth preview")
    ap.add_argument("folder", type=Path)
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--full", action="store_true", help="full frames with the arena (full_frame or sequence splits)")
    args = ap.parse_intermixed_args(argv)
    out = args.out or args.folder / ("preview_full.png" if args.full else "preview.png")
    if args.full:
        write_full_preview(args.folder, out, args.n)
    else:
        write_preview(args.folder, out, args.n)
    print(out)
    return 0


def cmd_verify(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m synth verify")
    ap.add_argument("folder", type=Path)
    args = ap.parse_intermixed_args(argv)
    problems = verify(args.folder)
    for line in problems:
        print(line)
    if not problems:
        print(f"{args.folder}: every shard present and intact")
    return 1 if problems else 0


def cmd_render(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m synth render", description="Preview any URDF as labelled depth.")
    ap.add_argument("urdf")
    ap.add_argument("--n", type=_positive("--n"), default=16)
    ap.add_argument("--out", type=Path, help="split folder (default data/render/<robot name>)")
    _common(ap)
    args = ap.parse_intermixed_args(argv)
    name = skeletons.load(args.urdf, package_dirs=tuple(args.package_dir), allow_outside=args.allow_outside).name
    out = args.out or Path("data") / "render" / name
    generate(_job(args.urdf, "render", args.n, out, args, [f"shard_size={max(args.n, 1)}"]), 1, None, not args.quiet)
    write_preview(out, out / "preview.png", args.n)
    print(f"{out}: {args.n} samples, preview {out / 'preview.png'}")
    empty = empty_samples(out)
    if empty:
        print(f"warning: {out}: {empty} of {args.n} samples hold almost no object (under 1% of the crop has "
              "depth on it): it lies beyond the sensor's range or is too small; set camera.distance, noise.range "
              "or cube_mm", file=sys.stderr)
    return 0


COMMANDS = {"all": cmd_all, "preview": cmd_preview, "verify": cmd_verify, "render": cmd_render}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    cmd = COMMANDS.get(argv[0]) if argv else None
    try:
        return cmd(argv[1:]) if cmd else cmd_generate(argv)
    except (skeletons.URDFError, DataError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
