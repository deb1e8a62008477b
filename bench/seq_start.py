"""python -m bench.seq_start [--objects mouse fish hand]   (after make bench-fullframe)

Should seq start from the previous frame's pose instead of para's estimate of each frame? On the
frames of bench-fullframe's sequences and recording with the object in view, each cropped at its
true keypoint centroid (the same crop for every variant), the mean error over the report's
keypoints of: para alone; seq from para (as the tracker runs it); seq from the previous frame's
seq estimate, moved into this frame's crop (one step); and seq from its own result on the
previous frame, frame after frame (chained); per data set. Writes results/fullframe/seq_start.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

VARIANTS = ("para", "seq_from_para", "seq_from_previous", "seq_chained")


def moved(state: torch.Tensor, before: np.ndarray, now: np.ndarray, cube_mm: float) -> torch.Tensor:
    """A state (1, T, 4, 4) of the crop centred at ``before`` (3,) mm as a state of the crop at ``now``:
    the root translated by the centres' difference in cube units (the crops share the camera's axes)."""
    shift = torch.eye(4, dtype=state.dtype)[None]
    shift[0, :3, 3] = torch.from_numpy((before - now) / (cube_mm / 2)).to(state.dtype)
    out = state.clone()
    out[:, 0] = shift @ out[:, 0]
    return out


@torch.no_grad()
def measure(run: Path, folders: list[Path]) -> dict[str, Any]:
    from bench.fullframe import sequences
    from infer import metrics
    from infer.estimator import PoseEstimator
    from skeletons.lie import transform_points
    from synth.camera import Intrinsics
    from train.preprocess import denormalize_joints

    est = PoseEstimator.load(run)
    m, cube = est.model, est.cube_mm
    _, kps = metrics.table_keypoints(est.skel)
    errs: dict[str, list[float]] = {v: [] for v in VARIANTS}
    for folder in folders:
        for s in sequences(folder):
            k = Intrinsics.from_array(s["intrinsics"])
            prev = None  # the previous frame's (seq-from-para state, chained state, crop centre)
            for frame, truth, present in zip(s["frames"], s["truth"], s["present"], strict=True):
                if not present:
                    prev = None
                    continue
                img, c = est.crop_around(frame, k, truth)
                x, ct = torch.from_numpy(img)[None, None].float(), torch.from_numpy(c[None]).float()
                start = m.initial(x)
                from_para, state = m.refine(x, ct, start)
                from_prev, chained, chain_state = from_para, from_para, state
                if prev is not None:
                    from_prev = m.refine(x, ct, moved(prev[0], prev[2], c, cube))[0]
                    chained, chain_state = m.refine(x, ct, moved(prev[1], prev[2], c, cube))
                prev = (state, chain_state, c)
                para = transform_points(m.tree_transforms(start), m.para.home)
                for name, kp in zip(VARIANTS, (para, from_para, from_prev, chained), strict=True):
                    mm = denormalize_joints(kp.double().numpy(), c[None], cube)[0]
                    errs[name].append(float(np.linalg.norm(mm[kps] - truth[kps], axis=-1).mean()))
    return {name: {"mean_mm": float(np.mean(e)), "median_mm": float(np.median(e)), "frames": len(e)} for name, e in errs.items()}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.seq_start", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", nargs="+", default=["mouse", "fish", "hand"])
    ap.add_argument("--data", type=Path, default=Path("data-fullframe"))
    ap.add_argument("--runs", type=Path, default=Path("runs-fullframe"))
    ap.add_argument("--out", type=Path, default=Path("results/fullframe/seq_start.json"))
    ap.add_argument("--results-md", type=Path, default=Path("RESULTS.md"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    res = {}
    for obj in args.objects:
        res[obj] = {d: measure(args.runs / obj / "seq-fast", [args.data / obj / d])
                    for d in ("sequences", "recording") if (args.data / obj / d).is_dir()}
        print(obj, json.dumps(res[obj]), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1))
    from bench.fullframe import write_section

    write_section(args.out.parent, args.results_md)  # RESULTS.md's section again, with this table
    return 0


if __name__ == "__main__":
    sys.exit(main())
