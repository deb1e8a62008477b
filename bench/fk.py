"""make bench-fk: poses/s of fk (free twists) and fk_dof (URDF joints) on the hand, beside
pytorch-kinematics on the same URDF, batch 4096, CPU, median of several runs."""

from __future__ import annotations

import argparse
from collections.abc import Callable

import pytorch_kinematics as pk
import torch

import skeletons
from infer.timing import calls_per_second


def poses_per_second(fn: Callable[[], object], batch: int, repeats: int) -> float:
    """Median throughput over ``repeats`` timed calls after one warm-up call."""
    return batch * calls_per_second(fn, repeats)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--object", default="hand")
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    skel = skeletons.load(args.object)
    gen = torch.Generator().manual_seed(0)
    lo, hi = skel.limits[:, 0].float(), skel.limits[:, 1].float()
    q = lo + (hi - lo) * torch.rand(args.batch, len(skel.dof_names), generator=gen)
    xi = 0.1 * torch.randn(args.batch, skel.num_keypoints, 6, generator=gen)
    chain = pk.build_chain_from_urdf(skel.urdf_path.read_bytes())
    th = torch.rand(args.batch, len(chain.get_joint_parameter_names()), generator=gen)
    rows = {
        "fk (free twists, paper Eq. 4)": poses_per_second(lambda: skel.fk(xi), args.batch, args.repeats),
        "fk_dof (URDF joints, PoE)": poses_per_second(lambda: skel.fk_dof(q), args.batch, args.repeats),
        "pytorch-kinematics forward_kinematics": poses_per_second(lambda: chain.forward_kinematics(th), args.batch, args.repeats),
    }
    print(f"{args.object}: {skel.num_keypoints} keypoints, {len(skel.dof_names)} DoF, batch {args.batch}, "
          f"float32, {args.threads} threads, median of {args.repeats}")
    for name, rate in rows.items():
        print(f"  {name:40s} {rate:12,.0f} poses/s")
    ratio = rows["fk_dof (URDF joints, PoE)"] / rows["pytorch-kinematics forward_kinematics"]
    print(f"  fk_dof / pytorch-kinematics: {ratio:.2f}x")


if __name__ == "__main__":
    main()
