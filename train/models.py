"""The four methods as torch modules: image (B, 1, R, R) [+ centre (B, 3) mm] -> keypoints
(B, T, 3) in cube units. deep-L2S outputs SE(3) twists that forward kinematics turns into joints."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

import skeletons
from skeletons.kinematics import Tree, compose, fk_joints
from skeletons.lie import exp, exp_bounded, inverse, log, skew, transform_points
from train.config import TrainConfig
from train.nets import ConvNet

FACING = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))  # object z towards the camera


def canonical_home(skel: skeletons.Skeleton, cube_mm: float) -> torch.Tensor:
    """The home pose as the initial state in cube units: centred, facing the camera, (T, 3)."""
    home = skel.home - skel.home.mean(0)
    return (home @ FACING.T / (cube_mm / 2000.0)).float()


class Baseline(nn.Module):
    """CNN-baseline: direct regression of 3T coordinates."""

    def __init__(self, cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float):
        super().__init__()
        self.trunk = ConvNet(cfg.net, cfg.input_px)
        self.head = nn.Linear(self.trunk.out_features, 3 * skel.num_keypoints)
        self.register_buffer("home", canonical_home(skel, cube_mm))
        nn.init.zeros_(self.head.weight)
        with torch.no_grad():
            self.head.bias.copy_(self.home.flatten())

    def forward(self, image: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        return self.head(self.trunk(image)).view(image.shape[0], -1, 3)


def bottleneck_size(pca_k: int, num_keypoints: int) -> int:
    """Deep Prior's k: ``pca_k``, but always narrower than the pose's 3T coordinates."""
    return max(1, min(pca_k, 3 * num_keypoints - 1))


class DeepPrior(nn.Module):
    """Deep Prior (Oberweger et al. 2015): CNN -> k-dim linear bottleneck -> 3T, the last layer
    initialised from the PCA of training poses (components and mean). k is below 3T, else the
    bottleneck constrains nothing (the mouse's 3T is 15)."""

    def __init__(self, cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float):
        super().__init__()
        self.trunk = ConvNet(cfg.net, cfg.input_px)
        k = bottleneck_size(cfg.pca_k, skel.num_keypoints)
        self.bottleneck = nn.Linear(self.trunk.out_features, k)
        self.prior = nn.Linear(k, 3 * skel.num_keypoints)

    def init_pca(self, joints: torch.Tensor) -> None:
        """Set the prior layer to the PCA of poses (N, T, 3): weight = components, bias = mean."""
        x = joints.reshape(joints.shape[0], -1).double()
        mean = x.mean(0)
        _, _, vt = torch.linalg.svd(x - mean, full_matrices=False)
        k = self.prior.in_features
        comps = vt[:k]
        if comps.shape[0] < k:
            comps = torch.cat([comps, torch.zeros(k - comps.shape[0], comps.shape[1], dtype=comps.dtype)])
        with torch.no_grad():
            self.prior.weight.copy_(comps.T.float())
            self.prior.bias.copy_(mean.float())

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        return self.bottleneck(self.trunk(image))

    def forward(self, image: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        return self.prior(self.encode(image)).view(image.shape[0], -1, 3)


def pivots(tree: Tree, home: torch.Tensor) -> torch.Tensor:
    """Where each node's twist is expressed: its parent's home position (root: the origin)."""
    return torch.stack([home[p] if p >= 0 else torch.zeros(3) for p in tree.parents])


def about(xi: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """Twists (..., T, 6) given about pivot points (T, 3) -> the same motions about the origin:
    ``Ad_{T(p)} (omega, nu) = (omega, nu + p x omega)``."""
    w, nu = xi[..., :3], xi[..., 3:]
    return torch.cat([w, nu + torch.cross(pivot.expand_as(w), w, dim=-1)], -1)


def rotation_6d(a: torch.Tensor) -> torch.Tensor:
    """Two 3-vectors (..., 6) -> the rotation (..., 3, 3) whose first two columns they span (Gram-Schmidt,
    Zhou et al. 2019): continuous over every rotation, where a rotation vector jumps at a half turn."""
    x = nn.functional.normalize(a[..., :3], dim=-1)
    y = nn.functional.normalize(a[..., 3:] - (x * a[..., 3:]).sum(-1, keepdim=True) * x, dim=-1)
    return torch.stack([x, y, torch.cross(x, y, dim=-1)], -1)


class Para(nn.Module):
    """deep-L2S-para: one CNN -> T twists -> forward kinematics (paper Eq. 4) from the home pose.

    The network's twist coordinates are taken about each keypoint's parent (the joint the bone
    turns about, :func:`about`) and the root's rotation is scaled up to reach any heading: the same
    tangent vectors, better conditioned for regression. ``root_rotation: 6d`` gives the root its
    rotation as two vectors (:func:`rotation_6d`) and its translation directly, instead of a twist.
    ``para_root: centre`` composes the twists down the skeleton hung from its centre keypoint
    (:meth:`Tree.centre`): a chain's depth and lever arms halve. Either way :meth:`local` gives the
    transforms on the skeleton's own tree, which seq refines."""

    def __init__(self, cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float):
        super().__init__()
        self.root_6d = cfg.root_rotation == "6d"
        self.trunk = ConvNet(cfg.net, cfg.input_px)
        self.head = nn.Linear(self.trunk.out_features, 6 * skel.num_keypoints + (3 if self.root_6d else 0))
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)  # zero twists (and the 6D root's identity below): the home pose at initialisation
        self.tree = Tree.from_parents(skel.parents)
        self.register_buffer("home", canonical_home(skel, cube_mm))
        root = self.tree.centre() if cfg.para_root == "centre" else 0
        self.rerooted = root != 0
        self.twist_tree, order = self.tree.rerooted(root) if self.rerooted else (self.tree, tuple(range(skel.num_keypoints)))
        # the twist tree's node i is keypoint order[i]; keypoint t is node unorder[t]. Derived, so not saved
        self.register_buffer("unorder", torch.argsort(torch.tensor(order)), persistent=False)
        self.register_buffer("pivot", pivots(self.twist_tree, self.home[list(order)]))
        self.up = [max(p, 0) for p in self.tree.parents]  # each keypoint's parent (a root: itself, masked below)
        self.register_buffer("is_root", torch.tensor([p < 0 for p in self.tree.parents])[:, None, None], persistent=False)
        scale = torch.full((skel.num_keypoints, 6), cfg.twist_scale)
        scale[0, :3] = cfg.root_rotation_scale
        self.register_buffer("scale", scale)
        self.register_buffer("identity_6d", torch.tensor([1.0, 0, 0, 0, 1, 0]), persistent=False)  # runs saved before it load

    def twist_local(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 1, R, R) -> each twist-tree node's local transform (B, T, 4, 4) in the home frame."""
        out = self.head(self.trunk(image))
        b, n = image.shape[0], self.home.shape[0]
        if not self.root_6d:
            return exp(about(self.scale * out.view(b, n, 6), self.pivot))
        joints = exp(about(self.scale[1:] * out[:, 9:].reshape(b, n - 1, 6), self.pivot[1:]))
        root = torch.cat([rotation_6d(self.identity_6d + out[:, :6]), (self.scale[0, 3:] * out[:, 6:9])[..., None]], -1)
        bottom = torch.tensor([0.0, 0, 0, 1], dtype=root.dtype, device=root.device).expand(b, 1, 4)
        return torch.cat([torch.cat([root, bottom], 1)[:, None], joints], 1)

    def transforms(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 1, R, R) -> each keypoint's accumulated transform (B, T, 4, 4), in keypoint order."""
        g = compose(self.twist_local(image), self.twist_tree)
        return g[:, self.unorder] if self.rerooted else g

    def local(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 1, R, R) -> each keypoint's local transform (B, T, 4, 4) on the skeleton's own tree."""
        if not self.rerooted:
            return self.twist_local(image)
        g = self.transforms(image)
        return torch.where(self.is_root, g, inverse(g[:, self.up]) @ g)

    def twists(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 1, R, R) -> (B, T, 6), about the origin of the home frame: the logarithms of :meth:`local`
        (the network's own outputs for a twist root on the skeleton's own tree)."""
        if self.root_6d or self.rerooted:
            return log(self.local(image))
        raw = self.head(self.trunk(image)).view(image.shape[0], -1, 6)
        return about(self.scale * raw, self.pivot)

    def forward(self, image: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        return transform_points(self.transforms(image), self.home)


class ParaDof(nn.Module):
    """deep-L2S-para with the URDF's own joints: joint values within limits, a root twist and a
    global log-scale (synthetic shapes vary in size), through ``Skeleton.fk_dof``."""

    def __init__(self, cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float):
        super().__init__()
        self.skel = skel
        d = len(skel.dof_names)
        self.trunk = ConvNet(cfg.net, cfg.input_px)
        self.head = nn.Linear(self.trunk.out_features, d + 7)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        lo, hi = skel.limits[:, 0].float(), skel.limits[:, 1].float()
        mid = torch.clamp(torch.zeros_like(lo), lo, hi)
        self.register_buffer("q_mid", mid)
        self.register_buffer("q_lo", lo)
        self.register_buffer("q_hi", hi)
        self.register_buffer("placement", (FACING / (cube_mm / 2000.0)).float())
        self.register_buffer("center_home", skel.home.mean(0).float())
        self.register_buffer("root_scale", torch.tensor([cfg.root_rotation_scale] * 3 + [cfg.twist_scale] * 3))
        self.d = d

    def forward(self, image: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        out = self.head(self.trunk(image))
        raw = out[:, : self.d]
        q = torch.where(raw >= 0, self.q_mid + (self.q_hi - self.q_mid) * torch.tanh(raw),
                        self.q_mid + (self.q_mid - self.q_lo) * torch.tanh(raw))
        root, log_s = self.root_scale * out[:, self.d : self.d + 6], out[:, -1:]
        pts = (fk_joints(q, self.skel.joints) - self.center_home) @ self.placement.T * torch.exp(log_s)[:, :, None]
        return transform_points(exp(root)[:, None], pts)


def patch_grid(points: torch.Tensor, center: torch.Tensor, cube_mm: float, patch: float, px: int) -> torch.Tensor:
    """Sampling grid (B, px, px, 2) of a square of ``patch`` x cube around normalised points (B, 3)
    in the crop of a cube centred at ``center`` (B, 3) mm (exact perspective, not weak). x and y in
    one product with a constant unit grid: what affine_grid makes, in a third of the ONNX ops
    (a batch-1 seq stage's time goes to small ops)."""
    h = cube_mm / 2
    cz = center[:, 2:3]
    z = cz + h * points[:, 2:3]
    gxy = (cz / h) * ((center[:, :2] + h * points[:, :2]) / z - center[:, :2] / cz)  # (B, 2): the patch's centre
    a = patch * cz / z  # (B, 1): its half-width
    return a[:, None, None, :] * _unit_grid(px, points) + gxy[:, None, None, :]


_UNIT_GRIDS: dict[tuple[int, torch.dtype, torch.device], torch.Tensor] = {}


def _unit_grid(px: int, like: torch.Tensor) -> torch.Tensor:
    """(px, px, 2) pixel centres of [-1, 1]^2, x along the last axis' first entry (columns), made once."""
    key = (px, like.dtype, like.device)
    if key not in _UNIT_GRIDS:
        base = (torch.arange(px, dtype=like.dtype, device=like.device) + 0.5) * (2.0 / px) - 1
        _UNIT_GRIDS[key] = torch.stack([base[None, :].expand(px, px), base[:, None].expand(px, px)], -1).contiguous()
    return _UNIT_GRIDS[key]


def local_motion(g: torch.Tensor, eta: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """``Ad_{g^-1} Ad_{T(p)} eta``: a motion (..., 6) of the outer frame about ``pivot`` p (..., 3) as a
    twist of g's (..., 4, 4) local frame, so that ``g e^{result} = e^{about(eta, p)} g``: with
    ``R, t`` of g, ``w' = R^T w`` and ``nu' = R^T nu + (R^T (p - t)) x w'``, the three rotated in one
    product. Through exp the local transform stays rigid; the product ``g^-1 e^xi g`` in float32 is
    not, and its error compounds down a 21-keypoint chain."""
    cols = torch.stack([eta[..., :3], eta[..., 3:], pivot - g[..., :3, 3]], -1)  # (..., 3, 3)
    w, nu, arm = (g[..., :3, :3].transpose(-1, -2) @ cols).unbind(-1)
    return torch.cat([w, nu + (skew(arm) @ w[..., None])[..., 0]], -1)


STATE_BOUND = 4.0  # state features (patch units): a keypoint further than this from its anchor is far anyway
MOTION_BOUND = 1.0  # a stage's motion per component (rad, cube units); linear below it, so a stage cannot explode


class Stage(nn.Module):
    """One seq stage: its patch and the partial skeleton around it -> a twist (6,).

    The state features are keypoint t's and its children's current estimates relative to the
    patch's anchor (in patch units): the patch shows where the bone should be, the features where
    it is now, so the stage can regress the move between them. A new stage outputs zero."""

    def __init__(self, cfg: TrainConfig, num_points: int):
        super().__init__()
        self.trunk = ConvNet(cfg.seq.net, cfg.seq.input_px)
        width = self.trunk.out_features
        self.head = nn.Sequential(nn.Linear(width + 3 * num_points, width), nn.ReLU(inplace=True), nn.Linear(width, 6))
        self.identity()

    def forward(self, patch: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.trunk(patch), state], -1))

    def identity(self) -> None:
        """Output zero (no motion): an untrained stage leaves the state as it is."""
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def reset(self) -> None:
        """Re-initialise every layer, then :meth:`identity`: zeroing the head alone would keep
        non-finite features of a diverged trunk (0 x NaN is NaN)."""
        for layer in self.modules():
            if isinstance(layer, (nn.Conv2d, nn.Linear)):
                layer.reset_parameters()
        self.identity()


class Seq(nn.Module):
    """deep-L2S-seq: T stage CNNs in kinematic order (``seq.sweeps`` such passes, each with stages of its
    own: stage k refines keypoint k mod T); the initial state is para's prediction.

    Stage t sees a local patch around its parent's current estimate (the root stage: its own, para's root
    estimate, or the crop centre) and the partial skeleton there, and regresses a motion of t's subtree about that
    anchor in the crop frame, ``M = e^eta``. Written as paper Eq. 7 it is
    ``g_{1:t} <- g_{1:t} e^dxi_t`` with ``dxi_t = Ad_{g_{1:t}^-1} eta`` (:func:`local_motion`): the
    same update on the manifold, in the coordinates the image shows."""

    def __init__(self, cfg: TrainConfig, skel: skeletons.Skeleton, cube_mm: float, para: Para | None = None):
        super().__init__()
        self.para = para if para is not None else Para(cfg, skel, cube_mm)
        for p in self.para.parameters():
            p.requires_grad_(False)
        self.parents = list(skel.parents)
        self.tree = Tree.from_parents(skel.parents)
        self.children_of = [[c for c, q in enumerate(self.parents) if q == t] for t in range(len(self.parents))]
        self.stages = nn.ModuleList(Stage(cfg, 1 + len(ch)) for _ in range(cfg.seq.sweeps) for ch in self.children_of)
        self.cube_mm, self.patch, self.px, self.scale = cube_mm, cfg.seq.patch, cfg.seq.input_px, cfg.seq.motion_scale
        self.upsample, self.root_at_estimate = cfg.seq.upsample, cfg.seq.root_anchor == "estimate"
        self.sweeps = cfg.seq.sweeps
        # para's home keypoints (T, 4) in homogeneous coordinates: g[:, :3, :] @ home_h[t] is one product a point
        self.register_buffer("home_h", nn.functional.pad(self.para.home, (0, 1), value=1.0), persistent=False)

    def tree_transforms(self, local: torch.Tensor) -> torch.Tensor:
        """Local transforms (B, T, 4, 4) -> accumulated g_{1:t} (B, T, 4, 4)."""
        return compose(local, self.tree)

    def para_view(self, image: torch.Tensor) -> torch.Tensor:
        """Para's input from seq's fine crop (B, 1, rR, rR): every r-th pixel from the centre of each
        r x r block, the pixel that para's own R x R crop samples (both crops are nearest-neighbour)."""
        r = self.upsample
        return image if r == 1 else image[..., r // 2 :: r, r // 2 :: r]

    def anchor(self, t: int, g_parent: torch.Tensor | None, x_t: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        """Where stage t's patch is centred (B, 3), normalised: its parent's current keypoint; for the
        root, its own current keypoint ``x_t`` (para's root estimate) or the crop centre."""
        if g_parent is not None:
            return g_parent[:, :3, :] @ self.home_h[self.parents[t]]
        return x_t if self.root_at_estimate else torch.zeros_like(center)

    def keypoints(self, local: torch.Tensor) -> torch.Tensor:
        """Local transforms (B, T, 4, 4) -> keypoints (B, T, 3)."""
        return transform_points(self.tree_transforms(local), self.para.home)

    def patch_pixels(self, image: torch.Tensor, center: torch.Tensor, anchor: torch.Tensor) -> torch.Tensor:
        """The crop's pixels (B, 1, px, px) in the square of ``patch`` x cube around normalised points (B, 3)."""
        grid = patch_grid(anchor, center, self.cube_mm, self.patch, self.px)
        return nn.functional.grid_sample(image, grid, mode="nearest", padding_mode="border", align_corners=False)

    def patch_at(self, image: torch.Tensor, center: torch.Tensor, anchor: torch.Tensor) -> torch.Tensor:
        """The local patch around normalised points (B, 3), depth re-centred on them."""
        return self.recentred(self.patch_pixels(image, center, anchor), anchor[:, 2:3, None, None])

    def recentred(self, patch: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """Patch pixels re-centred on their anchors' ``depth`` (broadcast against ``patch``), in patch
        units and clipped to [-1, 1]; background (1) stays background."""
        return torch.where(patch < 1, ((patch - depth) / self.patch).clamp(-1, 1), patch)

    def motion(self, raw: torch.Tensor) -> torch.Tensor:
        """A stage's raw output (..., 6) as its motion: scaled, and bounded to :data:`MOTION_BOUND` per
        component (linear below it)."""
        return MOTION_BOUND * torch.tanh(self.scale * raw / MOTION_BOUND)

    def keypoint(self, k: int) -> int:
        """The keypoint that stage k refines: sweep after sweep, each in kinematic order."""
        return k % len(self.parents)

    def update(self, k: int, image: torch.Tensor, center: torch.Tensor, g_parent: torch.Tensor | None,
               local: torch.Tensor) -> torch.Tensor:
        """Stage k's new local transform l_t (B, 4, 4) of its keypoint t, given t's parent's final g_{1:p} (None: root)."""
        t, kids, home = self.keypoint(k), self.children_of[self.keypoint(k)], self.home_h
        lt = local[:, t]
        g_t = lt if g_parent is None else g_parent @ lt
        x_t = g_t[:, :3, :] @ home[t]
        anchor = self.anchor(t, g_parent, x_t, center)
        points = x_t[:, None]  # (B, 1 + children, 3): t's keypoint and its children's, as they are now
        if kids:
            points = torch.cat([points, (g_t[:, None, :3, :] @ (local[:, kids] @ home[kids][..., None]))[..., 0]], 1)
        state = ((points - anchor[:, None]) / self.patch).flatten(1).clamp(-STATE_BOUND, STATE_BOUND)
        eta = self.motion(self.stages[k](self.patch_at(image, center, anchor), state))
        return lt @ exp_bounded(local_motion(g_t, eta, anchor))  # |omega| <= sqrt(3): eta's rotation is tanh-bounded

    def step(self, image: torch.Tensor, center: torch.Tensor, local: torch.Tensor, k: int) -> torch.Tensor:
        """Apply stage k: new local transforms (B, T, 4, 4)."""
        t = self.keypoint(k)
        p = self.parents[t]
        upd = self.update(k, image, center, None if p < 0 else self.tree_transforms(local)[:, p], local)
        return torch.cat([local[:, :t], upd[:, None], local[:, t + 1:]], 1)

    def initial(self, image: torch.Tensor) -> torch.Tensor:
        """Para's state (B, T, 4, 4) from seq's (fine) crop."""
        with torch.no_grad():
            return self.para.local(self.para_view(image))

    def forward(self, image: torch.Tensor, center: torch.Tensor | None = None, upto: int | None = None) -> torch.Tensor:
        """Para's state refined by stages 0..upto-1 (all by default) -> keypoints (B, T, 3)."""
        if center is None:
            raise ValueError("Seq needs the crop centre (B, 3) in mm")
        return self.refine(image, center, self.initial(image), upto)[0]

    def refine(self, image: torch.Tensor, center: torch.Tensor, local: torch.Tensor,
               upto: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """A state (B, T, 4, 4) refined by stages 0..upto-1 -> (keypoints (B, T, 3), the final state).

        Same result as applying :meth:`step` in order, in O(T) a sweep: in kinematic order, g_{1:p} of
        stage t's parent is final once stage p has run, and stage t changes only l_t."""
        n, count = len(self.stages) if upto is None else upto, len(self.parents)
        for sweep in range(self.sweeps):
            g: list[torch.Tensor] = []
            final: list[torch.Tensor] = []
            for t, p in enumerate(self.parents):
                k, g_parent = sweep * count + t, None if p < 0 else g[p]
                lt = self.update(k, image, center, g_parent, local) if k < n else local[:, t]
                final.append(lt)
                g.append(lt if g_parent is None else g_parent @ lt)
            local = torch.stack(final, 1)
            if (sweep + 1) * count >= n:
                break
        return transform_points(torch.stack(g, 1), self.para.home), local


def keypoint_loss(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Paper Eq. 8: sum over keypoints of the l2 distance, mean over the batch; (B, T, 3)."""
    dist = (pred - target).norm(dim=-1)
    if weights is not None:
        dist = dist * weights
    return dist.sum(-1).mean()


def mean_error_mm(pred: torch.Tensor, target: torch.Tensor, cube_mm: float) -> np.ndarray:
    """Per-sample mean keypoint error (B,) in mm."""
    return ((pred - target).norm(dim=-1).mean(-1) * cube_mm / 2).detach().cpu().numpy()
