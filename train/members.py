"""Several small networks trained alike from different seeds, their outputs averaged: an ensemble.

Each training of a small detector or verifier on the same frames misses other frames and scores
other empty frames high; their mean is steadier than any one of them (:mod:`train.detector`,
:mod:`train.verifier`).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from typing import TypeVar

import torch
from torch import nn

C = TypeVar("C")
T = TypeVar("T")


class Members(nn.Module):
    """Networks of one kind, their outputs averaged: as they are (a detector's heatmap logits), or,
    with ``probabilities``, the logit of their mean probability. A verifier needs the latter: one
    member sure of a wall top (logit 7, 0.999) and one doubting it (logit 0, 0.5) average to 0.97 as
    logits but to 0.75 as probabilities, and the members' confident mistakes are in different frames."""

    def __init__(self, nets: Sequence[nn.Module], probabilities: bool = False):
        super().__init__()
        self.nets = nn.ModuleList(nets)
        self.probabilities = probabilities

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = torch.stack([net(x) for net in self.nets])
        if not self.probabilities:
            return out.mean(0)
        # logit(mean sigmoid) = log sum sigmoid(l) - log sum sigmoid(-l), in log space, so that saturated members stay exact
        return torch.logsumexp(log_sigmoid(out), 0) - torch.logsumexp(log_sigmoid(-out), 0)


def log_sigmoid(x: torch.Tensor) -> torch.Tensor:
    """log sigmoid(x) from exp(-|x|), precise in both tails after export: ONNX Runtime's Sigmoid is precise in absolute
    terms only, so log(Sigmoid(-14)) (how F.logsigmoid exports) came out 0.06 off, and a verifier pair's logit with it."""
    return torch.clamp(x, max=0.0) - torch.log(1.0 + torch.exp(-x.abs()))


def combined(nets: Sequence[nn.Module], probabilities: bool = False) -> nn.Module:
    """A run's network from its members: the one itself (as runs made before members), else their
    :class:`Members` (``probabilities``: see there)."""
    return nets[0] if len(nets) == 1 else Members(nets, probabilities)


def fit_each(fit: Callable[[C], T], cfgs: Sequence[C], jobs: int | None = None) -> list[T]:
    """``fit`` of each member's config, in order, in up to ``jobs`` processes at once (default: one per core). Each
    process is a fresh interpreter on this one's torch thread count, so each network is the one this process would
    train, to the bit, and two members on two cores take the time of one. ``fit`` and what it is bound to travel by
    pickle (a :func:`functools.partial` of a module-level function and its data)."""
    jobs = min(len(cfgs), jobs or os.cpu_count() or 1)
    if jobs <= 1:
        return [fit(c) for c in cfgs]
    ctx = multiprocessing.get_context("spawn")  # not fork: a forked torch whose thread pool has started can hang
    with ctx.Pool(jobs, initializer=torch.set_num_threads, initargs=(torch.get_num_threads(),)) as pool:
        return pool.map(fit, cfgs, chunksize=1)
