"""python -m train --object mouse|path/to/robot.urdf --method baseline|deepprior|para|para-dof|seq [--preset fast] [--resume] [key=value ...]

Trains one method on data/<name>/{train,val} (make synth first) into runs/<name>/<method>-<preset>/, where
<name> is the built-in's name or the URDF's robot name. seq finds its para run or trains it first.
Under torchrun, training is data-parallel (DDP).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence

from skeletons import URDFError
from synth.shards import DataError
from train.config import ConfigError, resolve
from train.methods import NAMES, method
from train.run import RunError, run_dir


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--object", required=True, help="mouse, fish, hand or a path to a URDF")
    ap.add_argument("--package-dir", action="append", default=[], help="folder holding the URDF's package:// packages")
    ap.add_argument("--method", required=True, choices=NAMES)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--resume", action="store_true", help="continue the run's checkpoint (default: start afresh)")
    ap.add_argument("--stop-after", type=int, help="stop (checkpointed) after this many steps")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("overrides", nargs="*", help="config overrides, e.g. steps=500 seq.rollin=dagger")
    args = ap.parse_intermixed_args(argv)
    try:
        cfg = resolve(args.object, args.method, args.preset, args.overrides, tuple(args.package_dir))
        folder = run_dir(cfg)
        if folder.exists() and not args.resume:
            shutil.rmtree(folder)
        if method(cfg.method).trainer == "stages":
            from train.seq import train_seq

            metrics = train_seq(cfg, progress=not args.quiet)
        else:
            from train.loop import train

            metrics = train(cfg, stop_after=args.stop_after, progress=not args.quiet)
    except (ConfigError, DataError, RunError, URDFError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if metrics:
        keys = ("val_mean_mm", "val_median_mm", "train_samples_per_s", "rollin_ablation")
        summary = {k: v for k, v in metrics.items() if k in keys}
        print(f"{folder}: {json.dumps(summary)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
