"""python -m skeletons show NAME|PATH | check PATH | author [--out DIR]"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from skeletons.authoring import write_all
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
    else:
        print(f"ok: {skel.urdf_path}: {skel.num_keypoints} keypoints, {len(skel.dof_names)} degrees of freedom, "
              f"{len(skel.urdf.mesh_files)} mesh files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
