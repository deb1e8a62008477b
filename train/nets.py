"""CNN trunks from a :class:`NetSpec`: the paper's tables, AlexNet, or small fast nets."""

from __future__ import annotations

import torch
from torch import nn

from train.config import NetSpec


def _alexnet_features() -> nn.Sequential:
    """AlexNet's convolutional layers (Krizhevsky et al. 2012), one input channel."""
    return nn.Sequential(
        nn.Conv2d(1, 64, 11, 4, 2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
        nn.Conv2d(64, 192, 5, padding=2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
        nn.Conv2d(192, 384, 3, padding=1), nn.ReLU(inplace=True),
        nn.Conv2d(384, 256, 3, padding=1), nn.ReLU(inplace=True),
        nn.Conv2d(256, 256, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
    )


class ConvNet(nn.Module):
    """Image (B, 1, R, R) -> features (B, fc[-1]): conv [pool] ReLU blocks, then FC + ReLU layers."""

    def __init__(self, spec: NetSpec, input_px: int):
        super().__init__()
        if spec.alexnet:
            self.features = _alexnet_features()
        else:
            blocks: list[nn.Module] = []
            ch = 1
            for layer in spec.layers:
                blocks.append(nn.Conv2d(ch, layer.out, layer.k, layer.stride))  # valid, as in the paper
                if layer.pool:
                    blocks.append(nn.MaxPool2d(layer.pool, layer.pool_stride))
                blocks.append(nn.ReLU(inplace=True))
                ch = layer.out
            self.features = nn.Sequential(*blocks)
        with torch.no_grad():
            flat = self.features(torch.zeros(1, 1, input_px, input_px)).numel()
        fcs: list[nn.Module] = [nn.Flatten()]
        for width in spec.fc:
            fcs += [nn.Linear(flat, width), nn.ReLU(inplace=True)]
            flat = width
        self.fc = nn.Sequential(*fcs)
        self.out_features = flat

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.features(x))
