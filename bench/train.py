"""make bench-train: training samples/s per method and preset on this machine (random inputs of
the configured size; forward, backward and optimiser step; median of several steps)."""

from __future__ import annotations

import argparse
import statistics
import time

import torch

import skeletons
from train.config import resolve
from train.methods import NAMES, build
from train.models import Seq, keypoint_loss


def samples_per_s(obj: str, method: str, preset: str, batch: int | None, steps: int) -> float:
    cfg = resolve(obj, method, preset)
    skel = skeletons.load(obj)
    model = build(cfg, skel, 150.0)
    b = batch or cfg.batch
    image = torch.rand(b, 1, cfg.model_px, cfg.model_px) * 2 - 1
    center = torch.tensor([[0.0, 0.0, 650.0]]).repeat(b, 1)
    target = torch.randn(b, skel.num_keypoints, 3) * 0.3
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=1e-4)
    if isinstance(model, Seq):  # one stage step on a state, as seq trains
        local = model.initial(image)

        def loss_fn() -> torch.Tensor:
            return keypoint_loss(model.keypoints(model.step(image, center, local, 1)), target)
    else:
        def loss_fn() -> torch.Tensor:
            return keypoint_loss(model(image, center), target)
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        opt.zero_grad()
        loss_fn().backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    return b / statistics.median(times)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"{'preset':6s} {'object':6s} {'method':9s} {'batch':>5s} {'samples/s':>10s}")
    for preset, batch, steps in (("fast", None, 10), ("paper", 16, 3)):
        for obj in ("mouse", "fish", "hand"):
            for method in NAMES:
                if preset == "paper" and method in ("deepprior", "para-dof"):
                    continue  # same trunk as baseline / para
                rate = samples_per_s(obj, method, preset, batch, steps)
                print(f"{preset:6s} {obj:6s} {method:9s} {batch or resolve(obj, method, preset).batch:5d} {rate:10.0f}")


if __name__ == "__main__":
    main()
