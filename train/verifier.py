"""A learned verifier: does the cube at a candidate centre hold the object? A small CNN on two crops.

  python -m train.verifier --run POSE_RUN --detector DETECTOR_RUN --data DIR [--steps N] [key=value ...]

Single-frame detection proposes centres (the centre detector's heatmap peaks and the geometric
detector's blob, :mod:`infer.verify`), refines each as the pose network's crops are refined, and
asks the verifier about the cube there: the cube itself and a wider context (``context`` cubes: the
wall a wall top belongs to, the floor around a body), both as the pose network's normalised depth.
A heatmap that scores a wall top or a tank rim high is then overruled by what the cube looks like.

Training examples are mined from full-frame splits with the same proposals: a proposal whose refined
centre lies within ``pos_frac`` cubes of the true keypoint centroid is the object, beyond
``neg_frac`` it is not, every proposal in a frame without the object is not; the true centroid,
jittered, adds positives the proposals missed (training only). The thresholds that say "absent"
are chosen per frame (the likeliest proposal) on a validation split and saved with the run: one for
a centre that one detector proposed, a lower one for a centre that both proposed (two independent
detectors agreeing is evidence of its own). Reads
``DIR/<object>/detect_train`` and ``detect_val``; writes ``verifier-fast`` beside the pose run.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from skeletons.config import STRICT, Fraction, NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt, load, merge, parse_overrides
from synth.camera import Intrinsics
from synth.shards import Split
from train.config import detection_defaults
from train.loop import batch_indices, optimizer
from train.members import combined, fit_each
from train.preprocess import crop_normalized
from train.run import CONFIG, METRICS, RunError, load_network_run, save_json, save_weights

NAME = "verifier-fast"  # the run folder's name, beside the pose run (runs/<object>/)


@dataclass(frozen=True)
class VerifierConfig:
    """Settings of a verifier run (saved as its config.json; the run rebuilds itself from it)."""

    __pydantic_config__ = STRICT

    object: str = "mouse"
    cube_mm: PositiveFloat = 150.0  # the pose run's crop cube
    view: Literal["top", "front"] = "top"
    px: PositiveInt = 32  # pixels across each of the two crops
    context: PositiveFloat = 2.5  # the second crop's cube, in cubes
    width: PositiveInt = 16  # channels of the first stage (doubled at each of the next two)
    pos_frac: PositiveFloat = 0.2  # a refined proposal this near the true centroid (cubes) is the object
    neg_frac: PositiveFloat = 0.4  # ... this far or farther is not
    top: PositiveInt = 5  # heatmap peaks proposed per frame
    jitter: NonNegativeFloat = 0.08  # the true centroid's extra positives: jittered by this (cubes, sd)
    void: Fraction = 0.0  # training: chance that the context shows a drop-off or a narrow arm (see void_edges)
    steps: NonNegativeInt = 3000
    batch: PositiveInt = 64
    lr: PositiveFloat = 2e-3
    weight_decay: NonNegativeFloat = 1e-4
    seed: NonNegativeInt = 0
    threshold: Fraction = 0.5  # the likeliest proposal below this: absent (chosen on validation)
    threshold_agreed: Fraction = 0.5  # ... when both detectors proposed it
    # copies trained alike from seeds seed, seed + 1, ..., their probabilities averaged (train.members): each training scores
    # other empty frames high (the mouse's detect_val: the likeliest empty frame's proposal 0.958 and 0.999 from two seeds,
    # 0.844 from their pair). The threshold is lower and more frames are found; whether fewer empty frames are reported is
    # the object's (bench.fullframe.VERIFIER_ARGS: the hand's pair found 15 more of detect_val's 489 and reported as many)
    members: PositiveInt = 1
    # the crop's symmetric views whose probabilities are averaged, at inference and where the thresholds are chosen: 1, 2
    # (and its mirror image), 4 (and its flips) or 8 (and their transposes); only those training augments with (a front
    # view: 1 or 2). The network and its training do not change (see train/detection.yaml's mouse for the figures)
    views: PositiveInt = 1

    def __post_init__(self) -> None:
        if self.members < 1:
            raise ValueError(f"verifier setting members={self.members}: expected at least 1")
        if self.views not in ((1, 2, 4, 8) if self.view == "top" else (1, 2)):
            raise ValueError(f"verifier setting views={self.views}: expected 1, 2" + (", 4 or 8" if self.view == "top" else
                                                                                   " (a front view is not trained flipped upside down)"))


def config_for(obj: str, cube_mm: float, view: str, overrides: Sequence[str] = ()) -> VerifierConfig:
    """Defaults for an object's cube and view <- its section of ``detection.yaml`` <- ``key=value``
    overrides, checked by the strict loader (:mod:`skeletons.config`: unknown keys and mistyped values
    are one-line errors)."""
    raw = merge({"object": obj, "cube_mm": float(cube_mm), "view": view}, detection_defaults(obj, "verifier"))
    return load(VerifierConfig, merge(raw, parse_overrides(list(overrides))), f"{obj} verifier settings")


def verifier_input(depth_mm: np.ndarray, k: Intrinsics, center: np.ndarray, cfg: VerifierConfig) -> np.ndarray:
    """(2, px, px) float32 in [-1, 1]: the cube at ``center`` (3,) mm and its ``context``-cube
    surroundings, each as :func:`train.preprocess.crop_normalized` (holes and beyond: +1)."""
    c = np.asarray(center, np.float64)
    near = crop_normalized(depth_mm, k, c, cfg.cube_mm, cfg.px)[0]
    wide = crop_normalized(depth_mm, k, c, cfg.context * cfg.cube_mm, cfg.px)[0]
    return np.stack([near, wide]).astype(np.float32)


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, 2, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CropNet(nn.Module):
    """(B, 2, px, px) -> (B,) logit that the cube holds the object: three stride-2 blocks, global
    average pooling, one linear layer."""

    def __init__(self, width: int = 16):
        super().__init__()
        self.features = nn.Sequential(_block(2, width), _block(width, 2 * width), _block(2 * width, 4 * width))
        self.head = nn.Linear(4 * width, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x).mean((2, 3)))[:, 0]


# --- mining examples ------------------------------------------------------------------------------

# (frame mm, intrinsics) -> refined centres (3,) mm, each with whether both detectors proposed it
Proposer = Callable[[np.ndarray, Intrinsics], list[tuple[np.ndarray, bool]]]


@dataclass
class Examples:
    """Verifier inputs (N, 2, px, px), labels (N,) in {0, 1}, the frame each came from (N,), whether
    both detectors proposed it (N,), and per frame of the split whether it holds the object (F,)."""

    inputs: np.ndarray
    labels: np.ndarray
    frames: np.ndarray
    agreed: np.ndarray
    present: np.ndarray


def label_of(center: np.ndarray, truth: np.ndarray | None, cfg: VerifierConfig) -> float | None:
    """1 within ``pos_frac`` cubes of the true centroid, 0 beyond ``neg_frac`` or without an
    object, None between (left out of training)."""
    if truth is None:
        return 0.0
    d = float(np.linalg.norm(np.asarray(center) - truth)) / cfg.cube_mm
    return 1.0 if d <= cfg.pos_frac else 0.0 if d >= cfg.neg_frac else None


def truth_of(sample: dict[str, np.ndarray]) -> np.ndarray | None:
    """The keypoint centroid (3,) mm of a full-frame sample, or None when the object is absent."""
    if "present" in sample and not sample["present"]:
        return None
    return np.asarray(sample["keypoints"], np.float64).mean(0)


def mine(folder: Path, propose: Proposer, refine: Callable[[np.ndarray, Intrinsics, np.ndarray], np.ndarray | None],
         cfg: VerifierConfig, rng: np.random.Generator, limit: int | None = None, truths: bool = True) -> Examples:
    """Examples of every full frame of a split: its proposals, labelled, and with ``truths`` (and
    the object) two jittered true centroids, refined."""
    split = Split(folder)
    if "full" not in split.keys:
        raise ValueError(f"{folder}: no full frames; render it with full_frame=true")
    xs, ys, fs, agreed, present = [], [], [], [], []
    for i in range(min(limit or len(split), len(split))):
        s = split[i]
        d, k, truth = s["full"].astype(np.float32), Intrinsics.from_array(s["frame_intrinsics"]), truth_of(s)
        present.append(truth is not None)
        centres = list(propose(d, k))
        if truth is not None and truths:
            for _ in range(2):
                c = refine(d, k, truth + rng.normal(0, cfg.jitter * cfg.cube_mm, 3))
                if c is not None:
                    centres.append((c, False))
        for c, both in centres:
            y = label_of(c, truth, cfg)
            if y is not None:
                xs.append(verifier_input(d, k, c, cfg)), ys.append(y), fs.append(i), agreed.append(both)
    if not xs:
        raise ValueError(f"{folder}: no proposals in any frame")
    return Examples(np.stack(xs), np.array(ys, np.float32), np.array(fs), np.array(agreed, bool), np.array(present))


VOID_REACH = (0.15, 0.6)  # void_edges: an edge this far from the centre (cubes)


def void_edges(ctx: np.ndarray, rng: np.random.Generator, context: float) -> np.ndarray:
    """A context crop (px, px) with everything beyond a random edge, or outside a random strip
    through the centre, made void (+1, as holes and what lies beyond the clip): an elevated maze's
    arm or a table's edge, which open fields never show. Without it a verifier trained on open
    fields and cages takes the drop beside a mouse on a plus-maze arm as proof of no mouse (the
    held-out mazes: 36% of true centres cleared the mouse's threshold, 78% with the void filled in)."""
    px = ctx.shape[-1]
    theta = rng.uniform(0.0, np.pi)
    r = rng.uniform(*VOID_REACH) * px / context
    v, u = np.mgrid[0:px, 0:px] - (px - 1) / 2
    s = u * np.cos(theta) + v * np.sin(theta)
    far = np.abs(s) > r if rng.random() < 0.5 else s > r
    return np.where(far, np.float32(1.0), ctx)


def augment(x: np.ndarray, rng: np.random.Generator, transpose: bool, void: float = 0.0,
            context: float = 2.5) -> np.ndarray:
    """Random flips (and, seen from above, transposes) of a batch (B, 2, px, px); with chance
    ``void``, the context channel's :func:`void_edges`."""
    out = x.copy()
    for b in range(len(out)):
        if void and rng.random() < void:
            out[b, 1] = void_edges(out[b, 1], rng, context)
        if rng.random() < 0.5:
            out[b] = out[b, :, :, ::-1]
        if transpose and rng.random() < 0.5:
            out[b] = out[b, :, ::-1]
        if transpose and rng.random() < 0.5:
            out[b] = out[b].transpose(0, 2, 1)
    return out


# --- the threshold --------------------------------------------------------------------------------

def frame_cost(best: np.ndarray, agreed: np.ndarray, right: np.ndarray, present: np.ndarray, t: float, t_agreed: float,
               fp_weight: float = 5.0) -> float:
    """Misses + ``fp_weight`` x (frames without the object reported, or the wrong thing reported) when
    each frame's likeliest proposal (probability ``best``, both detectors' if ``agreed``, the object
    if ``right``) is reported at ``t`` (``t_agreed``) or above."""
    found = best >= np.where(agreed, t_agreed, t)
    return float((present & ~(right & found)).sum() + fp_weight * (found & ~right).sum())


def choose_thresholds(best: np.ndarray, agreed: np.ndarray, right: np.ndarray, present: np.ndarray) -> tuple[float, float]:
    """The (single-detector, agreed) thresholds of least :func:`frame_cost`, each midway in its gap;
    the agreed one no higher than the other."""
    def cands(x: np.ndarray) -> np.ndarray:
        v = np.unique(np.concatenate([x, [0.0, 1.0]]))
        return (v[:-1] + v[1:]) / 2
    one = cands(best[~agreed])
    costs = [(frame_cost(best, agreed, right, present, t, min(ta, t)), -t, -min(ta, t), t, min(ta, t))
             for t in one for ta in cands(best[agreed])]
    _, _, _, t, ta = min(costs)
    return float(t), float(ta)


def frame_best(probs: np.ndarray, ex: Examples) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame the likeliest proposal's probability (0 without proposals), whether both detectors
    proposed it, and whether it is the object."""
    n = len(ex.present)
    best, agreed, right = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
    for p, y, f, a in zip(probs, ex.labels, ex.frames, ex.agreed, strict=True):
        if p > best[f]:
            best[f], agreed[f], right[f] = p, a, y > 0.5
    return best, agreed, right


def symmetric_views(x: torch.Tensor, n: int) -> torch.Tensor:
    """Inputs (B, 2, px, px) as ``n`` of their symmetric views (n * B, ...), view by view: themselves, mirrored
    left-right, then (n >= 4) upside down and both, then (n = 8) those four transposed: the flips and transposes
    :func:`augment` trains with."""
    views = [x, x.flip(-1), x.flip(-2), x.flip(-1).flip(-2)][: min(n, 4)]
    return torch.cat(views + [v.transpose(-1, -2) for v in views] if n == 8 else views)


def view_probabilities(net: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, views: int) -> np.ndarray:
    """The probability (B,) float64 of each input (B, 2, px, px): ``net``'s sigmoid, averaged over ``views`` of it
    (:func:`symmetric_views`) in one call; training's threshold choice and inference both take it from here."""
    if views == 1:
        return torch.sigmoid(net(x)).double().numpy()
    return torch.sigmoid(net(symmetric_views(x, views))).double().reshape(views, -1).mean(0).numpy()


@torch.no_grad()
def probabilities(model: nn.Module, x: np.ndarray, batch: int = 512, views: int = 1) -> np.ndarray:
    """The probability (N,) of each input (N, 2, px, px), averaged over ``views`` of it (:func:`view_probabilities`)."""
    model.eval()
    return np.concatenate([view_probabilities(model, torch.from_numpy(x[i : i + batch]), views) for i in range(0, len(x), batch)])


# --- training and the run folder ----------------------------------------------------------------

def fit(cfg: VerifierConfig, ex: Examples, progress: bool = True) -> nn.Module:
    """The run's network trained on ``ex``: ``cfg.members`` of them from seeds ``cfg.seed``, ``cfg.seed`` + 1, ..."""
    seeds = [dataclasses.replace(cfg, seed=cfg.seed + m) for m in range(cfg.members)]
    return combined(fit_each(functools.partial(fit_one, ex=ex, progress=progress), seeds), probabilities=True)


def build(cfg: VerifierConfig) -> nn.Module:
    """The network of a run: one :class:`CropNet`, or :class:`train.members.Members` of ``cfg.members``."""
    return combined([CropNet(cfg.width) for _ in range(cfg.members)], probabilities=True)


def fit_one(cfg: VerifierConfig, ex: Examples, progress: bool = True) -> CropNet:
    """One network trained on ``ex`` from ``cfg.seed`` (positives weighted to balance the classes)."""
    torch.manual_seed(cfg.seed)
    model = CropNet(cfg.width)
    opt, sched = optimizer(model.parameters(), cfg, cfg.steps)
    rng = np.random.default_rng(cfg.seed)
    pos_weight = torch.tensor(max(1.0, float((ex.labels < 0.5).sum()) / max(float(ex.labels.sum()), 1.0)))
    t0, losses = time.perf_counter(), []
    for step in range(cfg.steps):
        model.train()
        idx = batch_indices(len(ex.labels), cfg.batch, step, cfg.seed)
        x = torch.from_numpy(augment(ex.inputs[idx], rng, cfg.view == "top", cfg.void, cfg.context))
        loss = F.binary_cross_entropy_with_logits(model(x), torch.from_numpy(ex.labels[idx]), pos_weight=pos_weight)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
        if progress and (step % 500 == 0 or step == cfg.steps - 1):
            print(f"seed {cfg.seed} step {step}/{cfg.steps} loss {np.mean(losses[-500:]):.4f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return model.eval()


def train(cfg: VerifierConfig, propose: Proposer, refine, data: Path, out: Path, train_split: str = "detect_train",
          val_split: str = "detect_val", progress: bool = True, limit: int | None = None) -> Path:
    """Mine ``data/<object>/<train_split>`` and ``val_split``, train, choose the threshold, write ``out``."""
    rng = np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    root = Path(data) / cfg.object
    ex = mine(root / train_split, propose, refine, cfg, rng, limit)
    val = mine(root / val_split, propose, refine, cfg, rng, limit, truths=False)
    mined = time.perf_counter() - t0
    if progress:
        print(f"mined {len(ex.labels)} examples ({int(ex.labels.sum())} positive) and {len(val.labels)} for validation "
              f"in {mined:.0f} s", flush=True)
    model = fit(cfg, ex, progress)
    best, agreed, right = frame_best(probabilities(model, val.inputs, views=cfg.views), val)
    present = val.present
    thr, thr_agreed = choose_thresholds(best, agreed, right, present)
    cfg = dataclasses.replace(cfg, threshold=thr, threshold_agreed=thr_agreed)
    out.mkdir(parents=True, exist_ok=True)
    save_weights(model, out)
    save_json(out / CONFIG, dataclasses.asdict(cfg))
    found = best >= np.where(agreed, thr_agreed, thr)
    save_json(out / METRICS, {"val": {"frames_with_object": int(present.sum()), "found_right": int((found & right).sum()),
                                      "frames_without_object": int((~present).sum()), "false_positives": int((found & ~present).sum()),
                                      "wrong_object": int((found & present & ~right).sum()), "threshold": thr,
                                      "threshold_agreed": thr_agreed, "agreed_frames": int((agreed & present).sum())},
                              "train_examples": int(len(ex.labels)), "train_positives": int(ex.labels.sum()),
                              "mine_seconds": mined, "train_seconds": time.perf_counter() - t0 - mined})
    return out


def load_verifier(folder: str | Path) -> tuple[VerifierConfig, nn.Module]:
    """(config, network in eval mode) of a verifier run folder."""
    return load_network_run(folder, VerifierConfig, build, "context", "verifier", "train.verifier")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.verifier", description="Train the detection verifier for a pose run.")
    ap.add_argument("--run", type=Path, required=True, help="the pose run whose crops the verifier judges")
    ap.add_argument("--detector", type=Path, help="the centre detector run proposing peaks (default: geometric proposals only)")
    ap.add_argument("--data", type=Path, required=True, help="folder holding <object>/detect_train and detect_val")
    ap.add_argument("--out", type=Path, help=f"the run folder (default: {NAME} beside the pose run)")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--train-split", default="detect_train")
    ap.add_argument("--val-split", default="detect_val")
    ap.add_argument("--limit", type=int, help="frames per split (a quick run)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("overrides", nargs="*", help="verifier settings, e.g. px=32 context=2.5")
    args = ap.parse_intermixed_args(argv)
    torch.set_num_threads(max(1, args.threads))
    from infer.estimator import PoseEstimator
    from infer.verify import proposals

    try:
        est = PoseEstimator.load(args.run, detector=args.detector or "geometric", verifier=None)
        cfg = config_for(est.skel.name, est.cube_mm, est.target.view, [*args.overrides, *([f"steps={args.steps}"] if args.steps else [])])

        def propose(d: np.ndarray, k: Intrinsics) -> list[tuple[np.ndarray, bool]]:
            return [(c, p.agreed) for c, p in est.refined(d, k, proposals(d, k, est.centre, est.geometric(d, k), top=cfg.top))]

        out = args.out or Path(args.run).parent / NAME
        folder = train(cfg, propose, est.refine, args.data, out, args.train_split, args.val_split, not args.quiet, args.limit)
    except (ValueError, RunError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    m = json.loads((folder / METRICS).read_text())["val"]
    print(f"{folder}: val found {m['found_right']}/{m['frames_with_object']} (wrong object {m['wrong_object']}), "
          f"false positives {m['false_positives']}/{m['frames_without_object']}, "
          f"thresholds {m['threshold']:.3f}, agreed {m['threshold_agreed']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
