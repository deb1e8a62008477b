"""Training loop for the single-network methods (baseline, deepprior, para, para-dof).

Every random choice of step s (batch order, augmentation) derives from (seed, s), so a run
resumed from a checkpoint continues exactly as if never stopped. Under torchrun each rank
trains on a disjoint share of every batch (DDP, gloo on CPU, nccl on GPU).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

import skeletons
from skeletons.skeleton import resolve_path
from train.config import TrainConfig, load_skeleton
from train.data import Prepared, augment, prepare
from train.methods import build, method
from train.models import keypoint_loss, mean_error_mm
from train.run import CONFIG, META, METRICS, load_state, load_weights, run_dir, save_json, save_state, save_weights


@dataclass(frozen=True)
class Rank:
    rank: int = 0
    world: int = 1
    owns_group: bool = False  # init_distributed made the process group, so the run ends it

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed() -> Rank:
    """Join the torchrun process group when launched by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    owns = world > 1 and not dist.is_initialized()
    if owns:
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return Rank(int(os.environ.get("RANK", "0")), world, owns)


def end_distributed(rank: Rank) -> None:
    """Wait for every rank, then end the process group this run made. Call it once DDP is released:
    a group left to the interpreter's exit can abort the process (SIGABRT in gloo's teardown)."""
    if rank.world > 1:
        dist.barrier()
    if rank.owns_group:
        dist.destroy_process_group()


def batch_indices(n: int, batch: int, step: int, seed: int) -> np.ndarray:
    """Indices of global step ``step``: consecutive slices of per-epoch permutations."""
    start = step * batch
    out = []
    while len(out) < batch:
        epoch, pos = divmod(start + len(out), n)
        perm = np.random.default_rng([seed, epoch]).permutation(n)
        out.extend(perm[pos : pos + batch - len(out)].tolist())
    return np.array(out)


def step_generator(seed: int, step: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed * 1_000_003 + step)


def optimizer(params, cfg: TrainConfig, steps: int) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler]:
    """Adam and its cosine schedule to 5% of the rate over ``steps``: one recipe for networks and seq stages."""
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    return opt, torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(steps, 1), eta_min=cfg.lr * 0.05)


def load_data(cfg: TrainConfig, skel: skeletons.Skeleton) -> tuple[Prepared, Prepared]:
    root = Path(cfg.data) / cfg.object
    return prepare(root / "train", skel, cfg), prepare(root / "val", skel, cfg, limit=cfg.val_samples)


@torch.no_grad()
def evaluate(model: nn.Module, data: Prepared, batch: int = 256) -> np.ndarray:
    """Per-sample mean keypoint error in mm."""
    model.eval()
    errs = [mean_error_mm(model(data.images[i : i + batch], data.centers[i : i + batch]), data.joints[i : i + batch],
                          data.cube_mm) for i in range(0, len(data), batch)]
    model.train()
    return np.concatenate(errs)


@torch.no_grad()
def per_keypoint_mm(model: nn.Module, data: Prepared, batch: int = 256) -> list[float]:
    model.eval()
    errs = [(model(data.images[i : i + batch], data.centers[i : i + batch]) - data.joints[i : i + batch]).norm(dim=-1)
            for i in range(0, len(data), batch)]
    model.train()
    return (torch.cat(errs).mean(0) * data.cube_mm / 2).tolist()


def write_meta(folder: Path, cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    save_json(folder / CONFIG, cfg.to_dict())
    builtin = skel.name in skeletons.BUILTINS and skel.urdf_path == resolve_path(skel.name)
    save_json(folder / META, {"urdf": skel.name if builtin else str(skel.urdf_path.resolve()), "skeleton_sha256": skel.sha256(),
                              "package_dirs": [str(Path(d).resolve()) for d in cfg.package_dirs],
                              "cube_mm": cube_mm, "keypoints": list(skel.keypoints), "parents": list(skel.parents),
                              "subsets": {k: list(v) for k, v in skel.subsets.items()}})


def checkpoint(folder: Path, model: nn.Module, opt: torch.optim.Optimizer, sched: Any, step: int,
               history: list[dict[str, Any]]) -> None:
    """Weights, then the state that resumes at ``step`` (weights first: a state never outruns them)."""
    save_weights(model, folder)
    save_state(folder, {"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "step": step,
                        "history": json.dumps(history)})


def train(cfg: TrainConfig, stop_after: int | None = None, progress: bool = True,
          data: tuple[Prepared, Prepared] | None = None) -> dict[str, Any]:
    """Train (or resume) the run of ``cfg``; stop early after ``stop_after`` steps (checkpointed)."""
    rank = init_distributed()
    torch.set_num_threads(max(1, cfg.threads // rank.world))
    skel = load_skeleton(cfg)
    train_set, val_set = data if data is not None else load_data(cfg, skel)
    folder = run_dir(cfg)
    torch.manual_seed(cfg.seed)
    model = build(cfg, skel, train_set.cube_mm)
    init = method(cfg.method).init
    if init is not None:
        init(model, train_set.joints)
    opt, sched = optimizer(model.parameters(), cfg, cfg.steps)
    start, history = 0, []
    state = load_state(folder)
    if state is not None:
        load_weights(model, folder)
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start, history = int(state["step"]), json.loads(state["history"])
    elif rank.main:
        write_meta(folder, cfg, skel, train_set.cube_mm)
    net = nn.parallel.DistributedDataParallel(model) if rank.world > 1 else model
    writer = SummaryWriter(str(folder / "tb")) if rank.main else None
    end = cfg.steps if stop_after is None else min(cfg.steps, stop_after)
    bar = tqdm(total=cfg.steps, initial=start, disable=not (progress and rank.main), unit="step",
               desc=f"{cfg.object}/{cfg.method}")
    t0, seen = time.perf_counter(), 0
    for step in range(start, end):
        idx = batch_indices(len(train_set), cfg.batch, step, cfg.seed)
        images, joints = augment(train_set.images[idx], train_set.joints[idx], cfg.augment, step_generator(cfg.seed, step))
        share = slice(rank.rank, None, rank.world)
        loss = keypoint_loss(net(images[share], train_set.centers[idx][share]), joints[share])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        seen += len(idx)
        if writer is not None:
            writer.add_scalar("train/loss", loss.item(), step)
        if rank.main and ((step + 1) % cfg.eval_every == 0 or step + 1 == cfg.steps):
            val = float(evaluate(model, val_set).mean())
            history.append({"step": step + 1, "val_mean_mm": val, "loss": float(loss.item())})
            writer.add_scalar("val/mean_mm", val, step)
            bar.set_postfix(val_mm=f"{val:.1f}", samples_s=f"{seen / (time.perf_counter() - t0):.0f}")
            if step + 1 < end:
                checkpoint(folder, model, opt, sched, step + 1, history)
        bar.update(1)
    bar.close()
    rate = seen / max(time.perf_counter() - t0, 1e-9)
    result: dict[str, Any] = {}
    if rank.main:
        checkpoint(folder, model, opt, sched, end, history)
        if end == cfg.steps:
            errs = evaluate(model, val_set)
            result = {"object": cfg.object, "method": cfg.method, "preset": cfg.preset, "steps": cfg.steps,
                      "val_mean_mm": float(errs.mean()), "val_median_mm": float(np.median(errs)),
                      "val_per_keypoint_mm": per_keypoint_mm(model, val_set), "train_samples_per_s": rate,
                      "history": history, "train_samples": len(train_set)}
            save_json(folder / METRICS, result)
        writer.close()
    del net  # DDP's reducer holds the group's pending work
    end_distributed(rank)
    return result
