"""Run folders: weights (safetensors), config.json, resumable state, metrics.json.

A run rebuilds its network from its own config.json, whatever the command line says. Nothing
here unpickles arbitrary objects: weights are safetensors, optimiser state loads with
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import nn

import skeletons
from skeletons.skeleton import is_urdf_path
from train.config import TrainConfig, from_dict

WEIGHTS, CONFIG, STATE, METRICS, META = "weights.safetensors", "config.json", "state.pt", "metrics.json", "meta.json"


class RunError(RuntimeError):
    """A run folder that is missing pieces or does not match; the message names the file."""


def run_folder(runs: str | Path, obj: str, method: str, preset: str, run_name: str = "") -> Path:
    """``<runs>/<object>/<method>-<preset>[-<run_name>]``: the one place that names run folders."""
    return Path(runs) / obj / (f"{method}-{preset}" + (f"-{run_name}" if run_name else ""))


def run_dir(cfg: TrainConfig) -> Path:
    return run_folder(cfg.runs, cfg.object, cfg.method, cfg.preset, cfg.run_name)


def find_runs(runs: str | Path, obj: str, preset: str, methods: tuple[str, ...]) -> dict[str, Path]:
    """Finished runs (with metrics.json) of each of ``methods`` for the object and preset."""
    found = {m: run_folder(runs, obj, m, preset) for m in methods}
    return {m: f for m, f in found.items() if (f / METRICS).is_file()}


def atomic_write(path: Path, write) -> None:
    """``write(tmp)`` then rename onto ``path``: a reader never sees a half-written file."""
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


def save_json(path: Path, obj: Any) -> None:
    atomic_write(path, lambda p: p.write_text(json.dumps(obj, indent=1)))


def save_weights(model: nn.Module, folder: Path) -> None:
    state = {k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}
    atomic_write(folder / WEIGHTS, lambda p: save_file(state, str(p)))


def load_weights(model: nn.Module, folder: Path) -> None:
    path = folder / WEIGHTS
    if not path.is_file():
        raise RunError(f"{path}: no weights; train this run first")
    state = load_file(str(path))
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise RunError(f"{path}: weights do not fit the network of its config.json "
                       f"(missing {missing[:3]}, unexpected {unexpected[:3]})")


def save_state(folder: Path, state: dict[str, Any]) -> None:
    atomic_write(folder / STATE, lambda p: torch.save(state, p))


def load_state(folder: Path) -> dict[str, Any] | None:
    path = folder / STATE
    return torch.load(path, weights_only=True) if path.is_file() else None


def load_config(folder: Path) -> TrainConfig:
    path = Path(folder) / CONFIG
    if not path.is_file():
        raise RunError(f"{path}: not a run folder (no config.json)")
    return from_dict(json.loads(path.read_text()), str(path))


def _candidates(urdf: str, dirs: list[Path]) -> list[Path]:
    """Where a run's URDF may be now: its recorded path, then files of the same name under ``dirs``."""
    recorded = Path(urdf)
    found = [recorded] if recorded.is_file() else []
    for d in dirs:
        found += sorted(p for p in Path(d).rglob(recorded.name) if p.is_file() and p not in found)
    return found


def find_skeleton(meta: dict[str, Any], meta_path: Path, package_dirs: tuple[str, ...] = ()) -> skeletons.Skeleton:
    """The skeleton a run was trained on, by checksum: at its recorded path, or (a run moved to
    another machine) under ``package_dirs``; a changed URDF is refused."""
    if not is_urdf_path(meta["urdf"]):
        skel = skeletons.load(meta["urdf"])
        if skel.sha256() != meta["skeleton_sha256"]:
            raise RunError(f"{meta_path}: trained on another version of the built-in {meta['urdf']}; train it again")
        return skel
    dirs = [Path(d) for d in (*package_dirs, *meta.get("package_dirs", []))]
    changed = None
    for path in _candidates(meta["urdf"], dirs):
        skel = skeletons.load(path, package_dirs=tuple(dirs))
        if skel.sha256() == meta["skeleton_sha256"]:
            return skel
        changed = path
    if changed is not None:
        raise RunError(f"{meta_path}: {changed} differs from the URDF the run was trained on "
                       f"(sha256 {meta['skeleton_sha256'][:12]}...); train again or pass the original with --package-dir")
    raise RunError(f"{meta_path}: URDF {meta['urdf']} not found; pass --package-dir with a folder that holds "
                   f"{Path(meta['urdf']).name} (and its packages)")


def load_model(folder: Path, package_dirs: tuple[str, ...] = ()) -> tuple[TrainConfig, skeletons.Skeleton, nn.Module, float]:
    """(config, skeleton, network with its weights, cube mm) of a finished or checkpointed run."""
    from train.methods import build

    folder = Path(folder)
    cfg = load_config(folder)
    meta_path = folder / META
    if not meta_path.is_file():
        raise RunError(f"{meta_path}: missing; the run never started training")
    meta = json.loads(meta_path.read_text())
    skel, cube = find_skeleton(meta, meta_path, package_dirs), float(meta["cube_mm"])
    model = build(cfg, skel, cube)
    load_weights(model, folder)
    model.eval()
    return cfg, skel, model, cube


def load_network_run(folder: str | Path, config_cls: type, make_net, marker: str, what: str, trainer: str) -> tuple[Any, nn.Module]:
    """(config, network in eval mode) of a small network's run folder (a detector's, a verifier's):
    its config.json as ``config_cls`` (lists become tuples; ``marker`` must be one of its keys) and
    its weights in ``make_net(config)``; a folder that is not one names what to run instead."""
    folder = Path(folder)
    path = folder / CONFIG
    if not path.is_file():
        raise RunError(f"{path}: not a {what} run (no config.json); train one with python -m {trainer}")
    raw = json.loads(path.read_text())
    known = {f.name for f in dataclasses.fields(config_cls)}
    if marker not in raw or set(raw) - known:
        raise RunError(f"{path}: not a {what} config (keys {sorted(set(raw) - known)[:3]} unknown or {marker} missing)")
    cfg = config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
    model = make_net(cfg)
    try:
        load_weights(model, folder)
    except RuntimeError as e:  # tensor shapes of another version of the network
        raise RunError(f"{folder}: weights do not fit this version's {what} network ({str(e).splitlines()[-1].strip()}); "
                       "train it again") from None
    return cfg, model.eval()
