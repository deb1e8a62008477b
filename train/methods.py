"""The table of methods: one row each, read by the trainer, the CLI, evaluation, reports and benchmarks.

Adding a method: its network in its own module, a row here, and its name in
``train.config.MethodName`` (the config's schema; the check below keeps the two equal).
"""

from __future__ import annotations

import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

import skeletons
from train.config import MethodName, TrainConfig
from train.models import Baseline, DeepPrior, Para, ParaDof, Seq


@dataclass(frozen=True)
class Method:
    """A method: ``name`` on the command line and in run folders, ``label`` in reports, ``paper`` its
    row in the paper's tables (None: not in the paper), ``colour`` (BGR) in overlays, ``build`` its
    network, ``trainer`` the loop that trains it (one network, or stage by stage), ``init`` an optional
    set-up from the training poses (Deep Prior's PCA)."""

    name: str
    label: str
    paper: str | None
    colour: tuple[int, int, int]
    build: Callable[[TrainConfig, skeletons.Skeleton, float], nn.Module]
    trainer: Literal["network", "stages"] = "network"
    init: Callable[[nn.Module, torch.Tensor], None] | None = None


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("baseline", "CNN-baseline", "CNN-baseline", (255, 0, 0), Baseline),
    Method("deepprior", "Deep Prior", "Deep prior", (255, 0, 255), DeepPrior, init=DeepPrior.init_pca),
    Method("para", "deep-L2S-para (free twists)", "deep-L2S-para", (0, 0, 255), Para),
    Method("para-dof", "deep-L2S-para (URDF joints)", None, (0, 165, 255), ParaDof),
    Method("seq", "deep-L2S-seq", "deep-L2S-seq", (0, 160, 0), Seq, trainer="stages"),
)}
NAMES = tuple(METHODS)
GROUND_TRUTH_COLOUR = (0, 0, 0)  # black in overlays, as the paper's figures

if set(NAMES) != set(typing.get_args(MethodName)):
    raise ImportError(f"train.methods lists {sorted(NAMES)} but train.config.MethodName is "
                      f"{sorted(typing.get_args(MethodName))}; keep the two equal")


def method(name: str) -> Method:
    """The row of ``name``; a clear error naming the known methods otherwise."""
    if name not in METHODS:
        raise ValueError(f"method {name!r}: expected one of {', '.join(NAMES)}")
    return METHODS[name]


def build(cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float) -> nn.Module:
    """The (untrained) network of ``cfg.method``."""
    return method(cfg.method).build(cfg, skel, cube_mm)
