"""A trained seq network with the stages of each tree level run together: the same keypoints, fewer ops.

In kinematic order a stage needs its parent's final transform and its own and its children's current
ones, so the stages of one tree level (the nodes at one depth) do not depend on each other: their
patches are sampled in one grid, their CNNs run as grouped convolutions and batched products, their
motions are composed at once. The hand's 23 stages are 5 levels, a fish's or a mouse's chain one stage
a level (run as :class:`train.models.Seq` runs them). A batch-1 stage is a few hundred small ops, so a
level costs about what one stage does. Inference only: built from a trained :class:`Seq`, whose stages
it copies (training changes a :class:`Seq`, never this).
"""

from __future__ import annotations

import torch
from torch import nn

from skeletons.lie import exp_bounded, transform_points
from train.models import STATE_BOUND, Seq, Stage, local_motion, patch_grid


class GroupedLinear(nn.Module):
    """m linear layers of one shape as one: (B, m, in) -> (B, m, out); a layer narrower than the
    widest ``in`` gets zero weights for the missing inputs (they multiply nothing)."""

    def __init__(self, layers: list[nn.Linear]):
        super().__init__()
        width = max(layer.in_features for layer in layers)
        w = torch.zeros(len(layers), width, layers[0].out_features)
        for j, layer in enumerate(layers):
            w[j, : layer.in_features] = layer.weight.detach().T
        self.register_buffer("weight", w)  # (m, in, out)
        self.register_buffer("bias", torch.stack([layer.bias.detach() for layer in layers]))  # (m, out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # one product per layer over the batch, (m, B, in) @ (m, in, out): per sample it would read the weights B times
        return (x.transpose(0, 1) @ self.weight).transpose(0, 1) + self.bias


def grouped_conv(convs: list[nn.Conv2d]) -> nn.Conv2d:
    """m convolutions of one shape as one grouped convolution: group j is convolution j."""
    c = convs[0]
    out = nn.Conv2d(c.in_channels * len(convs), c.out_channels * len(convs), c.kernel_size, c.stride, c.padding,
                    c.dilation, groups=len(convs), bias=c.bias is not None)
    with torch.no_grad():
        out.weight.copy_(torch.cat([k.weight for k in convs]))
        if c.bias is not None:
            out.bias.copy_(torch.cat([k.bias for k in convs]))
    return out


class GroupedStages(nn.Module):
    """m seq stages as one network: patches (B, m, px, px) and states (B, m, 3 k_j) zero-padded to
    the widest -> raw motions (B, m, 6), the same as each :class:`Stage` on its own."""

    def __init__(self, stages: list[Stage]):
        super().__init__()
        self.m = len(stages)
        layers = []
        for parts in zip(*(s.trunk.features for s in stages), strict=True):
            layers.append(grouped_conv(list(parts)) if isinstance(parts[0], nn.Conv2d) else parts[0])
        self.features = nn.Sequential(*layers)
        fc = [(GroupedLinear(list(parts)) if isinstance(parts[0], nn.Linear) else parts[0])
              for parts in zip(*(s.trunk.fc for s in stages), strict=True) if not isinstance(parts[0], nn.Flatten)]
        self.fc = nn.Sequential(*fc)
        self.hidden = GroupedLinear([s.head[0] for s in stages])
        self.out = GroupedLinear([s.head[2] for s in stages])

    def forward(self, patches: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        f = self.features(patches)
        f = self.fc(f.reshape(f.shape[0], self.m, -1))
        return self.out(torch.relu(self.hidden(torch.cat([f, state], -1))))


class LevelSeq(nn.Module):
    """``seq`` (trained) with each tree level's stages run together: (image, centre) -> keypoints
    (B, T, 3), :meth:`Seq.forward`'s, to float rounding."""

    def __init__(self, seq: Seq):
        super().__init__()
        self.seq = seq
        parents, count = seq.parents, len(seq.parents)
        depth = [0] * count
        for t, p in enumerate(parents):
            depth[t] = 0 if p < 0 else depth[p] + 1
        self.levels = [[t for t in range(count) if depth[t] == d] for d in range(max(depth) + 1)]
        self.groups = nn.ModuleDict()
        self.widest = {d: max(len(seq.children_of[t]) for t in level)  # per wide level: the most children a node of it has
                       for d, level in enumerate(self.levels) if len(level) > 1}
        for sweep in range(seq.sweeps):
            for d in self.widest:
                self.groups[f"{sweep}_{d}"] = GroupedStages([seq.stages[sweep * count + t] for t in self.levels[d]])
        order = [t for level in self.levels for t in level]  # the nodes as forward() stacks them, level by level
        self.node_at = [order.index(t) for t in range(count)]
        for d, level in enumerate(self.levels[1:], 1):
            self.register_buffer(f"parent_at_{d}", torch.tensor([order.index(seq.parents[t]) for t in level]), persistent=False)
        # per wide level: each node's children (padded with the identity's index, count) and the home points they move
        # (padded with the node's own: a padded point is the node's keypoint, and its weights are zero)
        for d, k in self.widest.items():
            level = self.levels[d]
            idx = [seq.children_of[t] + [count] * (k - len(seq.children_of[t])) for t in level]
            home = [[seq.home_h[c] if c < count else seq.home_h[t] for c in row] for t, row in zip(level, idx, strict=True)]
            self.register_buffer(f"kids_{d}", torch.tensor(idx), persistent=False)
            self.register_buffer(f"kid_home_{d}", torch.stack([torch.stack(r) for r in home]) if k else torch.zeros(len(level), 0, 4),
                                 persistent=False)

    def forward(self, image: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        seq, count = self.seq, len(self.seq.parents)
        local = seq.initial(image)
        for sweep in range(seq.sweeps):
            g = l_new = None  # (B, nodes so far, 4, 4) in level order: accumulated and new local transforms
            for d, level in enumerate(self.levels):
                if d == 0:  # the root, alone: as Seq runs it
                    lt = seq.update(sweep * count + level[0], image, center, None, local)[:, None]
                    g = l_new = lt
                    continue
                g_parent = g[:, getattr(self, f"parent_at_{d}")]  # every parent is final: a level above
                if len(level) == 1:
                    lt = seq.update(sweep * count + level[0], image, center, g_parent[:, 0], local)[:, None]
                    gt = g_parent @ lt
                else:
                    lt, gt = self._level(d, self.groups[f"{sweep}_{d}"], image, center, local, g_parent)
                g, l_new = torch.cat([g, gt], 1), torch.cat([l_new, lt], 1)
            local = l_new[:, self.node_at]
        return transform_points(g[:, self.node_at], seq.para.home)

    def _level(self, d: int, stages: GroupedStages, image: torch.Tensor, center: torch.Tensor, local: torch.Tensor,
               g_parent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One level's new local transforms and their accumulated ones, each (B, m, 4, 4), given its
        parents' final accumulated transforms (B, m, 4, 4)."""
        seq, level = self.seq, self.levels[d]
        b, m = image.shape[0], len(level)
        lt = local[:, level]
        g_t = g_parent @ lt
        anchor = (g_parent[..., :3, :] @ seq.home_h[[seq.parents[t] for t in level]][..., None])[..., 0]  # (B, m, 3)
        points = (g_t[..., :3, :] @ seq.home_h[level][..., None])[..., 0][:, :, None]  # (B, m, 1 + widest, 3)
        kids = getattr(self, f"kids_{d}")
        if self.widest[d]:  # a Python int: the traced graph has no branch
            ext = torch.cat([local, torch.eye(4, dtype=local.dtype).expand(b, 1, 4, 4)], 1)
            moved = g_t[:, :, None, :3, :] @ (ext[:, kids] @ getattr(self, f"kid_home_{d}")[..., None])
            points = torch.cat([points, moved[..., 0]], 2)
        state = ((points - anchor[:, :, None]) / seq.patch).flatten(2).clamp(-STATE_BOUND, STATE_BOUND)
        grid = patch_grid(anchor.reshape(-1, 3), center[:, None].expand(b, m, 3).reshape(-1, 3), seq.cube_mm, seq.patch, seq.px)
        pix = nn.functional.grid_sample(image, grid.reshape(b, m * seq.px, seq.px, 2), mode="nearest", padding_mode="border",
                                        align_corners=False).reshape(b, m, seq.px, seq.px)
        eta = seq.motion(stages(seq.recentred(pix, anchor[..., 2:3, None]), state))
        new = lt @ exp_bounded(local_motion(g_t, eta, anchor))
        return new, g_parent @ new


def levelled(model: nn.Module) -> nn.Module:
    """A seq network as :class:`LevelSeq` where its tree has a level of several nodes; any other as it is."""
    if isinstance(model, Seq) and any(len(children) > 1 for children in model.children_of):
        return LevelSeq(model).eval()
    return model
