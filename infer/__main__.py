"""python -m infer eval --object mouse [--preset fast] | predict FRAME --run RUN [--camera NAME | --intrinsics fx,fy,cx,cy]
[--background EMPTY] | export RUN --onnx OUT
| track RECORDING [RECORDING ...] --run RUN [--camera NAME | --intrinsics fx,fy,cx,cy] [--out DIR] [--jobs N]
| recentre --run RUN --split FOLDER [FOLDER ...] | provisional --run RUN --split FOLDER [FOLDER ...]"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

import skeletons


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
    e.add_argument("--object", required=True, help="mouse, fish, hand or the URDF a custom skeleton was trained from")
    e.add_argument("--package-dir", action="append", default=[], help="folder holding the URDF's package:// packages")
    e.add_argument("--preset", default="fast")
    e.add_argument("--runs", type=Path, default=Path("runs"))
    e.add_argument("--data", type=Path, default=Path("data"))
    e.add_argument("--out", type=Path, default=Path("reports"))
    e.add_argument("--limit", type=int, help="evaluate only the first N test frames")
    p = sub.add_parser("predict", help="keypoints of one depth frame as JSON, and an overlay PNG")
    p.add_argument("frame", type=Path, help="a depth frame in mm: 16-bit PNG or .npy")
    p.add_argument("--run", type=Path, required=True)
    cam = p.add_mutually_exclusive_group()
    cam.add_argument("--camera", help="a camera preset by name (synth.cameras), e.g. kinect2 (default: the skeleton's camera)")
    cam.add_argument("--intrinsics", help="fx,fy,cx,cy in pixels")
    p.add_argument("--background", type=Path,
                   help="the same view without the object: a frame, or a (T, H, W) .npy of frames (their per-pixel median)")
    p.add_argument("--overlay", type=Path, help="the overlay PNG (default: FRAME.overlay.png)")
    x = sub.add_parser("export", help="ONNX export with the FK layer inside, checked with onnxruntime")
    x.add_argument("run", type=Path, nargs="?", help="run folder (or name it by --object, --method, --preset)")
    x.add_argument("--object", help="mouse, fish, hand or a URDF: the run runs/<name>/<method>-<preset>")
    x.add_argument("--package-dir", action="append", default=[], help="folder holding the URDF's package:// packages")
    x.add_argument("--method", default="seq")
    x.add_argument("--preset", default="fast")
    x.add_argument("--runs", type=Path, default=Path("runs"))
    x.add_argument("--onnx", type=Path, help="output file (default reports/<name>/<method>.onnx)")
    _track_parser(sub)
    r = sub.add_parser("recentre", help="choose where the re-centring pass crops on full frames (saved in the run folder)")
    r.add_argument("--run", type=Path, required=True, help="a pose run (its detector and verifier beside it are used)")
    r.add_argument("--split", type=Path, nargs="+", required=True,
                   help="full frames it was not trained on, one folder or more, e.g. data/mouse/detect_val data/mouse/recentre_val")
    q = sub.add_parser("provisional", help="choose the second look at frames the verifier refused (saved in the run folder)")
    q.add_argument("--run", type=Path, required=True, help="a pose run with a verifier beside it, its re-centring chosen")
    q.add_argument("--split", type=Path, nargs="+", required=True,
                   help="full frames none of its networks was trained on, e.g. data/mouse/detect_val data/mouse/recentre_val")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "eval":
            from infer.evaluate import evaluate

            name = skeletons.load(args.object, package_dirs=tuple(args.package_dir)).name
            res = evaluate(name, args.runs, args.data, args.out, args.preset, args.limit)
            for m, r in res["methods"].items():
                mean = r["sets"][res["table_set"]]["mean_mm"]
                print(f"{name} {m:9s} mean {mean:6.2f} mm ({res['table_set']})  network FPS b1 {r['fps_batch1']:7.0f}  "
                      f"b64 {r['fps_batch64']:7.0f}")
            print(args.out / name / "report.md")
        elif args.cmd == "predict":
            return _predict(args)
        elif args.cmd == "track":
            return _track(args)
        elif args.cmd == "recentre":
            return _recentre(args)
        elif args.cmd == "provisional":
            return _provisional(args)
        else:
            from infer.export import export_onnx

            print(json.dumps(export_onnx(*_export_paths(args)), indent=1))
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


def _recentre(args: argparse.Namespace) -> int:
    """``infer recentre``: every candidate rule's mean on the split, and the one chosen."""
    from infer import metrics, recentring
    from infer.estimator import PoseEstimator

    est = PoseEstimator.load(args.run)
    got = recentring.calibrate(est, args.split, metrics.table_keypoints(est.skel)[1])
    for c in got["candidates"]:
        rule = recentring.Recentring(c["iters"], c["pull"], c["passes"], c["settle"])
        geo = (f", from the geometric detector's {c['mean_mm_geometric']:7.2f} mm ({c['passes_used_geometric']:.2f})"
               if "mean_mm_geometric" in c else "")
        print(f"{rule.label:58s} mean {c['mean_mm']:7.2f} mm ({c['passes_used']:.2f} passes), "
              f"from starts 1/3 cube off {c['mean_mm_offset']:7.2f} mm ({c['passes_used_offset']:.2f}){geo}")
    chosen, rough = recentring.Recentring(**got["chosen"]), recentring.Recentring(**got["rough"])
    which = " (those no verifier vouched for)" if got["starts"] == "vouched" else ""
    print(f"{args.run}: re-centring {chosen.label}; from rough starts{which} {rough.label}, "
          f"on {got['frames']} frames of {', '.join(map(str, args.split))} ({got['frames_geometric']} found right by the geometric detector) "
          f"-> {args.run / recentring.FILE}")
    return 0


def _provisional(args: argparse.Namespace) -> int:
    """``infer provisional``: every pair's figures on the splits, and the one chosen."""
    from infer import provisional
    from infer.estimator import PoseEstimator

    est = PoseEstimator.load(args.run)
    if est.verifier is None:
        raise ValueError(f"provisional: {args.run} has no verifier beside it (a second look is at what the verifier refused)")
    records = provisional.records_of(est, args.split)
    pair, table = provisional.choose(records)
    for r in table:
        name = "none taken" if r["threshold"] is None else f"threshold {r['threshold']:.2f}, fit >= {r['min_fit']:g}"
        print(f"{name:28s} right {r['right']:5d}  reported {r['reported']:3d}  wrong {r['wrong']:3d}  cost {r['cost']:5d}")
    path = provisional.write(args.run, pair, table, args.split, len(records["present"]))
    which = "none taken" if pair is None else f"threshold {pair.threshold:.2f}, fit >= {pair.min_fit:g}"
    print(f"{args.run}: second look {which}, on {len(records['present'])} frames of {', '.join(map(str, args.split))} -> {path}")
    return 0


def _export_paths(args: argparse.Namespace) -> tuple[Path, Path]:
    """(run folder, ONNX file) of ``infer export``: given, or named by object, method and preset."""
    from train.run import run_folder

    if args.run is None and args.object is None:
        raise ValueError("export: name the run folder, or --object (with --method, --preset)")
    name = None if args.object is None else skeletons.load(args.object, package_dirs=tuple(args.package_dir)).name
    run = args.run or run_folder(args.runs, name, args.method, args.preset)
    onnx = args.onnx or Path("reports") / (name or run.parent.name) / f"{run.name}.onnx"
    onnx.parent.mkdir(parents=True, exist_ok=True)
    return run, onnx


def _track_parser(sub) -> None:
    t = sub.add_parser("track", help="pose through a whole recording: session HDF5 + CSV, overlay MP4, summary plot")
    t.add_argument("recording", type=Path, nargs="+",
                   help="folder of 16-bit PNG/TIFF frames, .npy/.npz, .dat, .mkv/.avi (FFV1) or .bag; several: a study, see --jobs")
    t.add_argument("--run", type=Path, required=True)
    cam = t.add_mutually_exclusive_group()
    cam.add_argument("--camera", help="a camera preset by name (synth.cameras), e.g. kinect2, primesense, realsense-d435")
    cam.add_argument("--intrinsics", help="fx,fy,cx,cy in pixels")
    t.add_argument("--size", help="WxH of raw .dat frames, e.g. 512x424")
    t.add_argument("--out", type=Path, default=Path("sessions"))
    t.add_argument("--no-smooth", action="store_true", help="keypoints = the raw track (no Savitzky-Golay, no One-Euro)")
    t.add_argument("--resume", action="store_true", help="continue a killed run after its last complete chunk")
    t.add_argument("--chunk", type=int, default=128, help="frames per batch and per written chunk")
    t.add_argument("--recentre", type=int, choices=range(0, 4), metavar="{0,1,2,3}",
                   help="re-centring passes per tracked estimate (default: the run's, as infer recentre chose; fewer: faster)")
    t.add_argument("--video-frames", type=int, default=1800, help="frames in the overlay MP4 (0: none, -1: all)")
    t.add_argument("--no-background", action="store_true", help="detect on every frame (slow): for an object that stays put")
    t.add_argument("--nwb", action="store_true", help="also the session as NWB through ndx-pose (pip install -e .[nwb])")
    t.add_argument("--jobs", type=int, default=1, help="recordings tracked at once, one process and core each (a study)")


def _track(args: argparse.Namespace) -> int:
    from infer.track import TrackSettings

    frames = None if args.video_frames < 0 else args.video_frames
    if args.nwb:
        try:
            import ndx_pose  # noqa: F401  (before hours of tracking, not after)
        except ImportError:
            raise ValueError("--nwb needs ndx-pose: pip install -e .[nwb]") from None
    kw = {"camera": args.camera, "intrinsics": args.intrinsics, "size": args.size, "smooth": not args.no_smooth,
          "resume": args.resume, "video_frames": frames, "settings": TrackSettings(chunk=args.chunk, background=not args.no_background,
                                                                        recentre=args.recentre),
          "nwb": args.nwb}
    if len(args.recording) > 1 or args.jobs > 1:
        return _track_study(args, kw)
    from infer.track import track_files

    res = track_files(args.recording[0], args.run, args.out, **kw)
    n, sec = res["frames"], res["seconds"]
    busy = sum(v for k, v in sec.items() if k != "video")
    print(f"{n} frames in {busy:.1f} s = {n / max(busy, 1e-9):.0f} frames/s (decode, detect, crop, network, write; "
          f"overlay video apart: {sec.get('video', 0):.1f} s)", file=sys.stderr)
    print(", ".join(f"{k} {1000 * v / max(n, 1):.2f} ms/frame" for k, v in sec.items()), file=sys.stderr)
    for key in ("h5", "csv", "mp4", "png", "nwb"):
        if res.get(key):
            print(res[key])
    return 0


def _track_study(args: argparse.Namespace, kw: dict) -> int:
    """Several recordings over ``--jobs`` processes; each one's files, its error's line, and the study's frames/s."""
    from infer.study import track_study

    study = track_study(args.recording, args.run, args.out, args.jobs, **kw)
    for res in study.results.values():
        print(" ".join(str(res[key]) for key in ("h5", "csv", "mp4", "png", "nwb") if res.get(key)))
    for err in study.errors.values():
        print(f"error: {err}", file=sys.stderr)
    print(f"{len(study.results)} of {len(args.recording)} recordings, {study.frames} frames in {study.wall_s:.1f} s wall clock = "
          f"{study.frames / max(study.wall_s, 1e-9):.0f} frames/s over the study ({args.jobs} jobs; overlay videos, plots and "
          f"{study.startup_s:.1f} s of start-up included; {study.warm_fps:.0f} frames/s once each job is warm)", file=sys.stderr)
    return 1 if study.errors else 0


def _predict(args: argparse.Namespace) -> int:
    from infer.estimator import PoseEstimator
    from synth.camera import Intrinsics, project
    from synth.cameras import choose_intrinsics
    from synth.preview import depth_to_colour, draw_skeleton

    depth = load_frame(args.frame)
    if depth.ndim != 2:
        raise ValueError(f"{args.frame}: shape {depth.shape}; expected one depth frame (H, W)")
    est = PoseEstimator.load(args.run)
    cam = est.skel.sidecar.camera
    own = None if cam is None else Intrinsics(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height)
    k = choose_intrinsics(depth.shape, str(args.frame), args.camera, args.intrinsics, own, f"{est.skel.name}'s")
    res = est.estimate(depth, k, background=None if args.background is None else load_background(args.background, depth.shape))
    out = {"found": res.found, "reason": res.reason, "confidence": round(float(res.confidence), 4),
           "center_mm": None if res.center is None else [round(float(v), 2) for v in res.center],
           "keypoints_mm": None if not res.found else
           {n: [round(float(v), 2) for v in p] for n, p in zip(est.skel.keypoints, res.keypoints, strict=True)}}
    print(json.dumps(out, indent=1))
    if res.found:
        img = depth_to_colour(depth, float(res.center[2]), est.cube_mm * 2)
        draw_skeleton(img, project(k, res.keypoints.astype(np.float64)), list(est.skel.parents), colour=(255, 255, 255))
        path = args.overlay or args.frame.with_suffix(".overlay.png")
        cv2.imwrite(str(path), img)
        print(path, file=sys.stderr)
    return 0


def load_background(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """The view without the object (H, W) mm: one frame as it is, a (T, H, W) stack its per-pixel median."""
    from infer.detect import build_background

    bg = load_frame(path)
    if bg.ndim == 3:
        bg = build_background(bg)
    if bg.shape != tuple(shape):
        raise ValueError(f"{path}: background of shape {bg.shape}; expected the frame's {tuple(shape)}")
    return bg


if __name__ == "__main__":
    sys.exit(main())
