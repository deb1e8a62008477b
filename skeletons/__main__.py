"""python -m skeletons show NAME|PATH | check PATH | sidecar PATH [--out YAML] | author [--out DIR]"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from skeletons.authoring import write_all
from skeletons.derive import default_camera, default_cube_mm, sidecar_yaml
from skeletons.skeleton import BUILTIN_DIR, Skeleton, load
from skeletons.urdf import URDFError


def describe(s: Skeleton) -> str:
    """The keypoint tree, degrees of freedom and limits as indented text."""
    lines = [f"{s.name}: {s.num_keypoints} keypoints, {len(s.dof_names)} degrees of freedom ({s.urdf_path})"]
    children: dict[int, list[int]] = {}
    for t, p in enumerate(s.parents):
        children.setdefault(p, []).append(t)

    def walk(t: int, depth: int) -> None:
        x, y, z = (1000 * s.home[t]).tolist()
        link = "" if s.keypoint_links[t] == s.keypoints[t] else f" [link {s.keypoint_links[t]}]"
        lines.append(f"{'  ' * (depth + 1)}{t:2d} {s.keypoints[t]}{link}  home ({x:.1f}, {y:.1f}, {z:.1f}) mm")
        for c in children.get(t, []):
            walk(c, depth + 1)

    for root in children.get(-1, []):
        walk(root, 0)
    lines.append("degrees of freedom (lower, upper):")
    for name, (lo, hi) in zip(s.dof_names, s.limits.tolist(), strict=True):
        lines.append(f"  {name:24s} {lo:+.3f} {hi:+.3f} rad ({math.degrees(lo):+.0f}..{math.degrees(hi):+.0f} deg)")
    for sub, idx in s.subsets.items():
        if sub != "all":
            lines.append(f"subset {sub}: {len(idx)} keypoints")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skeletons", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for cmd in ("show", "check"):
        p = sub.add_parser(cmd, help="print the keypoint tree and joints" if cmd == "show" else "validate a URDF")
        p.add_argument("urdf", help="built-in name (mouse, fish, hand) or path to a URDF")
        p.add_argument("--package-dir", action="append", default=[], help="folder holding package:// packages")
        p.add_argument("--allow-outside", action="store_true", help="accept meshes outside the URDF's folder")
    p = sub.add_parser("sidecar", help="write a starting sidecar YAML (what the URDF gets by default) to edit")
    p.add_argument("urdf")
    p.add_argument("--out", type=Path, help="default: <urdf stem>.yaml beside the URDF")
    p.add_argument("--force", action="store_true", help="overwrite an existing sidecar")
    p.add_argument("--package-dir", action="append", default=[], help="folder holding package:// packages")
    p.add_argument("--allow-outside", action="store_true", help="accept meshes outside the URDF's folder")
    p = sub.add_parser("author", help="rewrite the built-in URDFs and mesh from skeletons/authoring.py")
    p.add_argument("--out", type=Path, default=BUILTIN_DIR)
    args = ap.parse_args(argv)
    if args.cmd == "author":
        for path in write_all(args.out):
            print(path)
        return 0
    try:
        skel = load(args.urdf, package_dirs=tuple(args.package_dir), allow_outside=args.allow_outside)
    except URDFError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if args.cmd == "show":
        print(describe(skel))
    elif args.cmd == "check":
        print(check_report(skel))
    else:
        out = args.out or skel.urdf_path.with_suffix(".yaml")
        if out.exists() and not args.force:
            print(f"error: {out}: exists; pass --force to overwrite it", file=sys.stderr)
            return 1
        out.write_text(sidecar_yaml(skel))
        print(out)
    return 0


def check_report(s: Skeleton) -> str:
    """What the URDF gives (keypoints, degrees of freedom, camera, cube, crop), each marked as the
    sidecar's or derived, and what a sidecar would change."""
    side = s.sidecar
    cam = side.camera or default_camera(s)
    src = lambda given: "sidecar" if given else "derived"  # noqa: E731
    lines = [f"ok: {s.urdf_path}: robot {s.name!r}, {len(s.urdf.mesh_files)} mesh files"
             + (f", sidecar {side.path}" if side.path else ", no sidecar"),
             f"  keypoints ({src(side.keypoints)}): {s.num_keypoints}: {', '.join(s.keypoints)}",
             f"  degrees of freedom: {len(s.dof_names)}: {', '.join(s.dof_names)}",
             f"  camera ({src(side.camera)}): {cam.width}x{cam.height}, fx {cam.fx:.1f}, view {cam.view}, "
             f"{cam.distance[0]:.2f}-{cam.distance[1]:.2f} m away",
             f"  cube ({src(side.cube_mm)}): {side.cube_mm or default_cube_mm(s):.0f} mm",
             f"  crop ({src(side.crop)}): " + (f"floor band {list(side.crop.floor_band)} mm" if side.crop and side.crop.floor_band
                                             else f"depth gate {side.crop.gate_mm if side.crop else 0:.0f} mm (0: half the cube)")]
    if side.path is None:
        lines.append(f"  a sidecar {s.urdf_path.with_suffix('.yaml').name} could name the keypoints (which links), subsets, "
                     "the camera (top or front view, intrinsics, distance), the cube, the crop and generator settings; "
                     f"python -m skeletons sidecar {s.urdf_path} writes one to edit")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
