"""Several small networks trained alike from different seeds, their outputs averaged: an ensemble.

Each training of a small detector or verifier on the same frames misses other frames and scores
other empty frames high; their mean is steadier than any one of them (:mod:`train.detector`,
:mod:`train.verifier`).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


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
        p = torch.sigmoid(out).mean(0).clamp(1e-7, 1 - 1e-7)
        return torch.log(p) - torch.log1p(-p)


def combined(nets: Sequence[nn.Module], probabilities: bool = False) -> nn.Module:
    """A run's network from its members: the one itself (as runs made before members), else their
    :class:`Members` (``probabilities``: see there)."""
    return nets[0] if len(nets) == 1 else Members(nets, probabilities)
