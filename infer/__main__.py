"""python -m infer eval --object mouse [--preset fast] | predict FRAME --run RUN [--fx --fy --cx --cy] | export RUN --onnx OUT"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np


def load_frame(path: Path) -> np.ndarray:
    """A depth frame in mm: 16-bit PNG (as depth cameras write) or .npy."""
    if path.suffix == ".npy":
        return np.load(path, allow_pickle=False)
    img = cv2.imread(str(path), cv2.IMREAD_ANYDEPTH)
    if img is None:
        raise ValueError(f"{path}: not a readable image")
    if img.dtype != np.uint16:
        raise ValueError(f"{path}: {img.dtype} image; expected a 16-bit depth PNG in millimetres")
    return img


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m infer", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("eval", help="evaluate every trained method of an object; write reports/<object>/")
    e.add_argument("--object", required=True)
    e.add_argument("--preset", default="fast")
    e.add_argument("--runs", type=Path, default=Path("runs"))
    e.add_argument("--data", type=Path, default=Path("data"))
    e.add_argument("--out", type=Path, default=Path("reports"))
    e.add_argument("--limit", type=int, help="evaluate only the first N test frames")
    p = sub.add_parser("predict", help="keypoints of one depth frame as JSON, and an overlay PNG")
    p.add_argument("frame", type=Path)
    p.add_argument("--run", type=Path, required=True)
    for k in ("fx", "fy", "cx", "cy"):
        p.add_argument(f"--{k}", type=float)
    p.add_argument("--overlay", type=Path)
    x = sub.add_parser("export", help="ONNX export with the FK layer inside, checked with onnxruntime")
    x.add_argument("run", type=Path)
    x.add_argument("--onnx", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "eval":
            from infer.evaluate import evaluate

            res = evaluate(args.object, args.runs, args.data, args.out, args.preset, args.limit)
            for m, r in res["methods"].items():
                mean = r["sets"][res["table_set"]]["mean_mm"]
                print(f"{args.object} {m:9s} mean {mean:6.2f} mm ({res['table_set']})  network FPS b1 {r['fps_batch1']:7.0f}  "
                      f"b64 {r['fps_batch64']:7.0f}")
            print(args.out / args.object / "report.md")
        elif args.cmd == "predict":
            return _predict(args)
        else:
            from infer.export import export_onnx

            print(json.dumps(export_onnx(args.run, args.onnx), indent=1))
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


def _predict(args: argparse.Namespace) -> int:
    from infer.estimator import PoseEstimator
    from synth.camera import Intrinsics, project
    from synth.preview import depth_to_colour, draw_skeleton

    est = PoseEstimator.load(args.run)
    depth = load_frame(args.frame)
    cam = est.skel.sidecar.camera
    vals = [getattr(args, k) if getattr(args, k) is not None else (getattr(cam, k) if cam else None) for k in ("fx", "fy", "cx", "cy")]
    if any(v is None for v in vals):
        raise ValueError("intrinsics: pass --fx --fy --cx --cy (this skeleton has no camera defaults)")
    k = Intrinsics(*vals, depth.shape[1], depth.shape[0])
    res = est.estimate(depth, k)
    out = {"found": res.found, "reason": res.reason, "keypoints_mm": None if not res.found else
           {n: [round(float(v), 2) for v in p] for n, p in zip(est.skel.keypoints, res.keypoints, strict=True)}}
    print(json.dumps(out, indent=1))
    if res.found:
        img = depth_to_colour(depth, float(res.center[2]), est.cube_mm * 2)
        draw_skeleton(img, project(k, res.keypoints.astype(np.float64)), list(est.skel.parents), colour=(255, 255, 255))
        path = args.overlay or args.frame.with_suffix(".overlay.png")
        cv2.imwrite(str(path), img)
        print(path, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
