"""deep-L2S-seq training: stages in kinematic order, each on the states that its roll-in makes.

Roll-in ``learned``: stage t trains on the states that the trained stages < t produce from
para's prediction (computed once per data set and cached in the run). ``reference``: on states
where every earlier stage took the reference action (its subtree translated onto the ground
truth). ``dagger``: per sample, learned with probability beta, else reference. The loss of stage
t is paper Eq. 8 over keypoint t and its descendants, the keypoints its action moves.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from skeletons.lie import exp
from train.config import TrainConfig, load_skeleton
from train.data import Prepared
from train.loop import batch_indices, evaluate, load_data, optimizer, per_keypoint_mm, step_generator, train, write_meta
from train.models import Para, Seq, keypoint_loss, mean_error_mm
from train.run import METRICS, RunError, atomic_write, load_config, load_weights, run_dir, save_json, save_weights

PARA_NETWORK = ("input_px", "net", "twist_scale", "root_rotation_scale", "root_rotation")  # what seq rebuilds para from


def para_config(cfg: TrainConfig) -> TrainConfig:
    """The config of the para run that seq starts from."""
    return dataclasses.replace(cfg, method="para", run_name="")


def find_or_train_para(cfg: TrainConfig, data: tuple[Prepared, Prepared], progress: bool) -> Path:
    """The para run that seq starts from; trained first when missing or unfinished."""
    pcfg = para_config(cfg)
    folder = run_dir(pcfg)
    if not (folder / METRICS).is_file():
        train(pcfg, progress=progress, data=data)
    saved = load_config(folder)
    for key in PARA_NETWORK:
        if getattr(saved, key) != getattr(pcfg, key):
            raise RunError(f"{folder}/config.json: {key} is {getattr(saved, key)!r}, seq's config has "
                           f"{getattr(pcfg, key)!r}; train para again (python -m train --method para ...)")
    return folder


@torch.no_grad()
def run_stages(model: Seq, data: Prepared, local: torch.Tensor, t: int, batch: int = 512) -> torch.Tensor:
    """Apply stage t to every sample's state."""
    out = [model.step(data.images[i : i + batch], data.centers[i : i + batch], local[i : i + batch], t)
           for i in range(0, len(data), batch)]
    return torch.cat(out)


@torch.no_grad()
def initial_states(model: Seq, data: Prepared, batch: int = 512) -> torch.Tensor:
    return torch.cat([model.initial(data.images[i : i + batch]) for i in range(0, len(data), batch)])


def reference_action(model: Seq, local: torch.Tensor, target: torch.Tensor, t: int) -> torch.Tensor:
    """The reference policy's move at t: translate t's subtree so that keypoint t lands on its target."""
    g = model.tree_transforms(local)[:, t]
    x = model.keypoints(local)[:, t]
    delta = (g[:, :3, :3].transpose(1, 2) @ (target[:, t] - x)[..., None])[..., 0]  # home-frame translation
    step = torch.eye(4).repeat(len(local), 1, 1)
    step[:, :3, 3] = delta
    upd = local[:, t] @ step
    return torch.cat([local[:, :t], upd[:, None], local[:, t + 1:]], 1)


def train_stage(model: Seq, cfg: TrainConfig, data: Prepared, states: torch.Tensor, t: int, steps: int,
                subtree: list[int]) -> None:
    """Fit stage t alone on (image, state) pairs with the subtree's Eq. 8 loss."""
    stage = model.stages[t]
    opt, sched = optimizer(stage.parameters(), cfg, steps)
    weights = torch.zeros(states.shape[1])
    weights[subtree] = 1.0
    for step in range(steps):
        idx = batch_indices(len(data), cfg.batch, step, cfg.seed * 7919 + t)
        local = states[idx]
        if cfg.seq.noise > 0:
            gen = step_generator(cfg.seed + 17 * t, step)
            jitter = torch.randn(len(idx), local.shape[1], 6, generator=gen) * torch.tensor([0.2] * 3 + [1.0] * 3)
            local = local @ exp(cfg.seq.noise * jitter)
        pred = model.keypoints(model.step(data.images[idx], data.centers[idx], local, t))
        loss = keypoint_loss(pred, data.joints[idx], weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()


def fit(model: Seq, cfg: TrainConfig, train_set: Prepared, val_set: Prepared, rollin: str, steps: int,
        init_train: torch.Tensor, progress: bool) -> tuple[list[float], list[int]]:
    """Train every stage in order with the given roll-in; returns the val error after each stage
    and the stages that were reset.

    A stage that leaves the validation error higher than before it is reset to the identity:
    a bad stage would otherwise hand its outliers to every stage after it (the fish's stage 14
    took the validation error from 1.4 mm to NaN through stages 15-21)."""
    tree = model.tree
    learned, reference = init_train.clone(), init_train.clone()
    rng = np.random.default_rng(cfg.seed)
    curve, resets = [], []
    before = float(evaluate_upto(model, val_set, 0).mean())
    for t in tqdm(range(len(model.stages)), disable=not progress, desc=f"seq stages ({rollin})", unit="stage"):
        if rollin == "learned":
            states = learned
        elif rollin == "reference":
            states = reference
        else:
            pick = torch.from_numpy(rng.random(len(train_set)) < cfg.seq.beta)
            states = torch.where(pick[:, None, None, None], learned, reference)
        train_stage(model, cfg, train_set, states, t, steps, tree.subtree(model.keypoint(t)))
        after = float(evaluate_upto(model, val_set, t + 1).mean())
        if not after <= before:  # worse on validation (or not finite): keep the state as it was
            model.stages[t].reset()
            resets.append(t)
            after = before
        learned = run_stages(model, train_set, learned, t)
        with torch.no_grad():
            reference = reference_action(model, reference, train_set.joints, model.keypoint(t))
        curve.append(after)
        before = after
    return curve, resets


@torch.no_grad()
def evaluate_upto(model: Seq, data: Prepared, upto: int, batch: int = 256) -> np.ndarray:
    """Per-sample mean error (mm) after para and stages 0..upto-1."""
    return np.concatenate([mean_error_mm(model(data.images[i : i + batch], data.centers[i : i + batch], upto=upto),
                                         data.joints[i : i + batch], data.cube_mm) for i in range(0, len(data), batch)])


def cached_initial_states(model: Seq, data: Prepared, folder: Path) -> torch.Tensor:
    path = folder / "para_states_train.safetensors"
    if path.is_file():
        cached = load_file(str(path))["local"]
        if cached.shape[0] == len(data):
            return cached
    states = initial_states(model, data)
    atomic_write(path, lambda p: save_file({"local": states.contiguous()}, str(p)))
    return states


def train_seq(cfg: TrainConfig, progress: bool = True, data: tuple[Prepared, Prepared] | None = None) -> dict[str, Any]:
    """Train para if needed, then seq's stages; records the roll-in ablation in metrics.json.
    Stages train on one process: under torchrun every rank would train every stage into one folder."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1:
        raise RunError(f"seq: its stages train on one process, not under torchrun (WORLD_SIZE={world}); train para with "
                       "torchrun, then run python -m train --method seq without it (it reuses the para run)")
    torch.set_num_threads(cfg.threads)
    skel = load_skeleton(cfg)
    train_set, val_set = data if data is not None else load_data(cfg, skel)
    r = cfg.seq.upsample
    para_dir = find_or_train_para(cfg, (train_set.every(r), val_set.every(r)), progress)
    folder = run_dir(cfg)
    write_meta(folder, cfg, skel, train_set.cube_mm)
    save_json(folder / "para_run.json", {"para_run": str(para_dir)})
    t0 = time.perf_counter()

    def fresh() -> Seq:
        torch.manual_seed(cfg.seed)
        para = Para(para_config(cfg), skel, train_set.cube_mm)
        load_weights(para, para_dir)
        return Seq(cfg, skel, train_set.cube_mm, para)

    model = fresh()
    init_train = cached_initial_states(model, train_set, folder)
    para_val = float(evaluate_upto(model, val_set, 0).mean())
    curve, resets = fit(model, cfg, train_set, val_set, cfg.seq.rollin, cfg.seq.steps, init_train, progress)
    save_weights(model, folder)
    seconds = time.perf_counter() - t0
    errs = evaluate(model, val_set)
    ablation = {}
    if cfg.seq.ablation:
        for rollin in ("learned", "reference", "dagger"):
            other = fresh()
            ablation[rollin] = fit(other, cfg, train_set, val_set, rollin, cfg.seq.ablation_steps, init_train, False)[0][-1]
    metrics = {"object": cfg.object, "method": "seq", "preset": cfg.preset, "rollin": cfg.seq.rollin,
               "val_mean_mm": float(errs.mean()), "val_median_mm": float(np.median(errs)),
               "val_per_keypoint_mm": per_keypoint_mm(model, val_set), "para_val_mean_mm": para_val,
               "val_mean_mm_after_stage": curve, "stages_reset": resets, "train_seconds": seconds, "para_run": str(para_dir),
               "rollin_ablation": {"steps_per_stage": cfg.seq.ablation_steps, "val_mean_mm": ablation},
               "train_samples": len(train_set),
               "train_samples_per_s": len(model.stages) * cfg.seq.steps * cfg.batch / max(seconds, 1e-9)}
    save_json(folder / METRICS, metrics)
    save_json(folder / "history.json", curve)
    return metrics
