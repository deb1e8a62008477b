"""PoseEstimator: a full depth frame in mm -> keypoints (T, 3) in mm in the camera frame.

Detection (:mod:`infer.detect`: the floor and the object on it, or the nearest layer; with a
background, what moved; or the learned centre detector, :mod:`infer.centre_detector`; with a
verifier, both propose and it chooses, :mod:`infer.verify`), then the same cube crop and
normalisation as training (:mod:`train.preprocess`), the trained network, a re-centred second pass,
and a confidence (the verifier's probability, else :mod:`infer.confidence`).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from torch import nn

from infer import provisional, recentring
from infer.centre_detector import CentreDetector
from infer.confidence import confidence
from infer.detect import Detection, Grid, Plane, Target, cross_rows, detect, floor_plane, make_grid
from infer.runtime import Compiled, onnx_cache
from infer.verify import Proposal, Verifier, distinct, proposals
from synth.camera import Intrinsics
from train.data import floor_of
from train.levels import levelled
from train.models import Seq
from train.preprocess import denormalize_joints, object_crop, refine_center
from train.run import load_model

# Full frames: after the first estimate, crop again around its keypoint centroid (training crops are
# centred on the true one; exactly where, and how many times: the run's rule, infer.recentring; one pass
# without it) and estimate again. The detected centre of a hand is pulled towards the forearm (median
# 40 mm off): test_full mean, para, 100 frames, 0 -> 1 pass: hand 49.4 -> 21.8 mm, fish 3.28 -> 3.24,
# mouse 10.69 -> 10.89. For single frames a seq run's passes before the last are its para alone
# (ParaPass): A/B on test_full, pipeline FPS 1.12x (mouse) and 1.41x (hand); mean over found frames on
# 400 more frames per object mouse 9.13 -> 9.17 mm, fish 4.38 -> 4.54 (+3.5%). The tracker keeps the
# whole network: with para first the fish's sequences went 1.47 -> 2.14 mm.
DETECTOR_RUN = "detector-fast"  # a learned centre detector's run folder, beside the pose run (runs/<object>/)
VERIFIER_RUN = "verifier-fast"  # a detection verifier's run folder, beside the pose run
DISTINCT = 0.2  # refined proposals nearer than this (cubes) to an earlier one are the same candidate
# When the verifier vouches for no candidate, its likeliest is cropped again around the pose network's
# estimate there and judged once more: the verifier is sharp to centring (1.00 at the true centre,
# 0.00-0.70 at 20-90 mm from it) and the network re-centres the cube as training's crops are. Frames
# found right of those with the object, test_full + sequences + 400 more per object, none -> this:
# mouse 483 -> 487 of 524, fish 510 -> 526 of 557, hand 502 -> 509 of 533; empty frames reported
# unchanged (1, 0, 1). The 3 likeliest found 0-2 more, but reported one more empty hand frame, at
# 3x the cost; a likeliest under RESCUE_MIN is not tried (a third fewer calls, the same frames found).
RESCUE = 1
RESCUE_MIN = 0.003
# Tried and not kept (the mouse, seq, no background; detect_val / test_full found of 706 / 359, empty frames reported of
# 194 / 41, wrong objects; cost = misses + 5 x (reported + wrong)). Half the mouse's test_full misses are home cages, where
# the heatmap's peak is at the mouse but the depth under it is the wire lid's or its frame's. After the heatmap's peaks,
# a candidate at the farther layer seen around the first peak (the 25th percentile of the window's depths more than
# 0.3 cubes beyond its near layer, when 15% of its pixels lie there): test_full 313 -> 320 (mean 8.38 -> 7.79 mm), but
# detect_val 632 -> 640 with 1 -> 4 wrong objects (one under an operant chamber's grid floor at 1.000), cost 79 -> 86; a
# gap of 0.9 cubes: 637 found, 2 wrong, cost 79 (test_full 314, 7.35 mm); candidates at the window's 50th, 75th and 90th
# percentiles beyond 0.2 cubes past its near layer: detect_val 638 found, 3 wrong, cost 83, test_full 320, 1 wrong, cost 56 ->
# 44 (of test_full's home-cage misses, 8 had their first peak within 25 mm of the mouse across the image but 66-164 mm
# too near, the verifier at 0.88-1.00 on the true centre); with the verifier trained again on proposals
# that hold that candidate: its threshold 0.989 -> 0.995, detect_val 613 found, 2 reported (cost 113). The verifier's
# threshold through the whole pipeline instead of its choice on detect_val's proposals (0.989): 0.97 has detect_val's
# least cost (641 found, 0 reported, cost 70) but reports one of test_full's 41 empty frames (frame 59: 0.98880 against 0.98884).
# What is kept instead: a second, lower threshold for the likeliest refused candidate whose pose also fits the cube's
# points (infer.provisional, PoseEstimator.fit), chosen per pose run on detect_val + recentre_val.


def find_run(run: Path, choice: str | Path | None, beside: str, what: str, trainer: str) -> Path | None:
    """A learned helper run to use: ``choice`` itself (a run folder), None or "geometric" for none,
    "auto" for the folder ``beside`` next to the pose run when it exists (else none)."""
    if choice is None or choice == "geometric":
        return None
    if choice == "auto":
        path = Path(run).parent / beside
        return path if (path / "config.json").is_file() else None
    if not (Path(choice) / "config.json").is_file():
        raise ValueError(f"{what} {choice}: not a {what} run folder (no config.json); expected None, "
                         f"'geometric', 'auto' or a folder written by python -m {trainer}")
    return Path(choice)


def find_detector(run: Path, detector: str | Path | None) -> Path | None:
    """The learned centre detector (:data:`DETECTOR_RUN` for "auto"), or None: geometric (:mod:`infer.detect`)."""
    return find_run(run, detector, DETECTOR_RUN, "detector", "train.detector")


def find_verifier(run: Path, verifier: str | Path | None) -> Path | None:
    """The detection verifier (:data:`VERIFIER_RUN` for "auto"), or None: the detector's own choice."""
    return find_run(run, verifier, VERIFIER_RUN, "verifier", "train.verifier")


@dataclass(frozen=True)
class Estimate:
    """keypoints (T, 3) mm in the camera frame, or None with ``reason`` when no object was found;
    ``confidence`` in [0, 1]: how well the posed skeleton explains the depth there (0 when not found)."""

    keypoints: np.ndarray | None
    center: np.ndarray | None = None
    reason: str = ""
    confidence: float = 0.0
    fit: float | None = None  # a second look's pose fit (infer.provisional); None where there was none

    @property
    def found(self) -> bool:
        return self.keypoints is not None


def as_intrinsics(intrinsics: Intrinsics | dict | Sequence[float] | None, shape: tuple[int, int]) -> Intrinsics:
    """Intrinsics from an Intrinsics, a mapping with fx, fy, cx, cy, or (fx, fy, cx, cy); checked."""
    h, w = shape
    if intrinsics is None:
        raise ValueError("intrinsics: missing; pass fx, fy, cx, cy of the depth camera")
    if isinstance(intrinsics, Intrinsics):
        k = intrinsics
    elif isinstance(intrinsics, dict):
        missing = [key for key in ("fx", "fy", "cx", "cy") if key not in intrinsics]
        if missing:
            raise ValueError(f"intrinsics: missing {missing}; expected fx, fy, cx, cy")
        k = Intrinsics(float(intrinsics["fx"]), float(intrinsics["fy"]), float(intrinsics["cx"]), float(intrinsics["cy"]), w, h)
    else:
        vals = list(intrinsics)
        if len(vals) != 4:
            raise ValueError(f"intrinsics: expected (fx, fy, cx, cy), got {len(vals)} numbers")
        k = Intrinsics(*(float(v) for v in vals), w, h)
    if (k.width, k.height) != (w, h):
        raise ValueError(f"intrinsics: made for {k.width}x{k.height}, the frame is {w}x{h}")
    k.check("intrinsics")
    return k


def check_depth(depth: np.ndarray) -> np.ndarray:
    """A (H, W) depth frame in mm as float32; clear errors for anything else."""
    if not isinstance(depth, np.ndarray):
        raise ValueError(f"depth: expected a numpy array (H, W) in mm, got {type(depth).__name__}")
    if depth.ndim != 2 or min(depth.shape) < 8:
        raise ValueError(f"depth: expected shape (H, W) of at least 8 x 8, got {depth.shape}")
    if depth.dtype not in (np.uint16, np.float32, np.float64, np.int32, np.uint32):
        raise ValueError(f"depth: expected uint16 or float millimetres, got dtype {depth.dtype}")
    d = depth.astype(np.float32)
    if depth.dtype == np.uint16:
        return d  # finite and >= 0 by type
    bad = ~np.isfinite(d)
    if bad.any():
        raise ValueError(f"depth: {int(bad.sum())} pixels are NaN or inf; mark missing depth with 0")
    if (d < 0).any():
        raise ValueError("depth: negative values; expected millimetres >= 0 (0 = missing)")
    return d


@lru_cache(maxsize=4096)
def _ransac_tries(n: int) -> np.ndarray:
    """The 32 point triples (32, 3) that training's RANSAC draws from ``n`` points (seed 0)."""
    idx = np.random.default_rng(0).integers(0, n, (32, 3))
    idx.setflags(write=False)
    return idx


def training_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The plane that training's crops fit (``train.preprocess._dominant_plane``: RANSAC, 32 tries
    on at most ~800 of ``points`` (N, 3) mm, seed 0, 4 mm), its tries at once instead of in a
    Python loop, each triple's cross product written out as np.cross computes it: the same tries,
    so the same plane to float rounding, 1.6-2.1x the loop-free version before it (50-11,000 points)."""
    p = points[:: max(1, len(points) // 800)]
    idx = _ransac_tries(len(p))
    a = p[idx[:, 0]]
    u, v = p[idx[:, 1]] - a, p[idx[:, 2]] - a
    normals = cross_rows(u, v)
    norms = np.sqrt(np.einsum("ij,ij->i", normals, normals))
    ok = norms >= 1e-9
    if not ok.all():
        if not ok.any():
            return np.array([0, 0, -1.0]), 0.0
        normals, norms, a = normals[ok], norms[ok], a[ok]
    n = normals / norms[:, None] * np.where(normals[:, 2] > 0, -1.0, 1.0)[:, None]
    d = np.einsum("ij,ij->i", n, a)
    dist = p @ n.T  # in place from here: the same figures, without three more (N, 32) arrays
    dist -= d
    counts = np.count_nonzero(np.abs(dist, out=dist) < 4.0, axis=0)
    best = int(np.argmax(counts))  # the first of the best, as the loop's strict >
    return n[best], float(d[best])


class Remembered:
    """:func:`training_plane`, keeping the last plane it fitted: a crop takes the floor of the
    refinement's last step (a few mm from the crop's centre) instead of fitting its own. On the
    mouse's test_full (seq, 3 passes, 400 frames, one process, 3 rounds alternated), the re-centring
    passes and the first crop so: the same 314 frames found, mean over found 9.86 -> 9.69 mm, 0.94x
    the time per frame (11.95 -> 11.24 ms, the rounds' median). Tried and not kept: the floor fitted
    once, at a pass's start, for every step and the crop: 0.88x the time, but 9.86 -> 10.75 mm."""

    def __init__(self) -> None:
        self.last: Plane | None = None  # None until it has fitted one

    def __call__(self, points: np.ndarray) -> Plane:
        self.last = training_plane(points)
        return self.last


SECOND_CENTRES = True  # each heatmap peak refused also judged at a second centre (infer.centre_detector)
# ... taken only where the verifier's probability clears this share of the way from its threshold to 1: the hand's second
# centres found right on detect_val and test_full scored 0.962-1.000, the mouse's 0.998-1.000; the one empty frame of the
# hand's sequences they reported 0.901 (its threshold 0.863), a centre 3.8 m away. Chosen on detect_val (seq, no
# background; cost = misses + 5 x (empty frames reported + wrong objects)) at 0, 0.25, 0.5, 0.75, 0.9: the hand 50, 47, 47,
# 48, 48; the mouse 67, 67, 67, 68, 68; the largest of the least cost
SECOND_MARGIN = 0.5


class ParaPass(nn.Module):
    """A seq network's para estimate alone, on seq's crop: where the re-centring pass crops. Its
    keypoints' centroid is what that pass needs, and it costs a fraction of the stages."""

    def __init__(self, seq: Seq):
        super().__init__()
        self.seq = seq

    def forward(self, image: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        return self.seq.para(self.seq.para_view(image))


class PoseEstimator:
    """Load a run (para, seq with its para, or any other method) and estimate poses."""

    def __init__(self, run: Path, cfg, skel, model: torch.nn.Module, cube_mm: float, recentre: int | None = None,
                 detector: Path | None = None, verifier: Path | None = None, backend: str = "onnxruntime"):
        self.run, self.cfg, self.skel, self.model, self.cube_mm = run, cfg, skel, model.eval(), cube_mm
        self.floor, self._recentre = floor_of(cfg), recentre
        # where the re-centring passes crop and how many (infer.recentring); the same from starts no verifier vouched
        # for; whether the run's own rule was chosen on vouched starts
        self.recentring, self.rough, self.vouched_starts = recentring.read_rules(run)
        self.target = Target.of(skel, cube_mm, cfg.gate_mm)
        self.centre = None if detector is None else CentreDetector.load(detector, self.target, backend)
        self.verifier = None if verifier is None else Verifier.load(verifier, self.target, backend)
        self.provisional = None if verifier is None else provisional.read(run)  # a second look at refused frames
        cache = onnx_cache(run)
        self.net = Compiled(levelled(self.model), backend, f"{run}: pose network", cache)  # a tree's levels at once
        self.first_net = self.net if not isinstance(self.model, Seq) else Compiled(  # the passes that only re-centre
            ParaPass(self.model), backend, f"{run}: its para pass", None if cache is None else cache / "para-pass")
        self._background: tuple[weakref.ref, Intrinsics, Grid, Plane | None] | None = None

    @property
    def recentre(self) -> int:
        """Passes that re-centre the cube on the estimate: the run's (:attr:`recentring`) unless given."""
        return self.recentring.passes if self._recentre is None else self._recentre

    @classmethod
    def load(cls, run_dir: str | Path, recentre: int | None = None, detector: str | Path | None = "auto",
             verifier: str | Path | None = "auto", backend: str = "onnxruntime") -> PoseEstimator:
        """``recentre``: passes that re-centre the cube on the estimate (see :meth:`estimate_batch`;
        None: the run's, :mod:`infer.recentring`);
        ``detector``: which proposes the object (:func:`find_detector`: "geometric", "auto" or a
        learned detector's run folder); ``verifier``: which judges the proposals
        (:func:`find_verifier`: None, "auto" or a verifier's run folder); ``backend``: what runs the
        networks (:mod:`infer.runtime`: "onnxruntime" or "torch")."""
        run = Path(run_dir)
        cfg, skel, model, cube = load_model(run)
        return cls(run, cfg, skel, model, cube, recentre, find_detector(run, detector), find_verifier(run, verifier), backend)

    @torch.no_grad()
    def predict_crops(self, images: torch.Tensor, centers: torch.Tensor, first: bool = False) -> np.ndarray:
        """Normalised crops (B, 1, R, R) and their centres (B, 3) mm -> keypoints (B, T, 3) mm;
        ``first``: a pass that only re-centres the cube (a seq run's para estimate, :class:`ParaPass`)."""
        net = self.first_net if first else self.net
        return denormalize_joints(net(images, centers).double(), centers.double(), self.cube_mm).numpy()

    def predict_batch(self, crops: Sequence[tuple[np.ndarray, np.ndarray]], first: bool = False) -> np.ndarray:
        """(network input, centre mm) pairs -> keypoints (B, T, 3) mm (``first``: see :meth:`predict_crops`)."""
        images = torch.from_numpy(np.stack([c[0] for c in crops]))[:, None]
        return self.predict_crops(images, torch.from_numpy(np.stack([c[1] for c in crops])).float(), first)

    def background_model(self, background: np.ndarray, k: Intrinsics, shape: tuple[int, int]) -> tuple[Grid, Plane | None]:
        """The background's detection grid and floor plane (top view), made once per background array."""
        cached = self._background
        if cached is not None and cached[0]() is background and cached[1] == k:
            return cached[2], cached[3]
        if not isinstance(background, np.ndarray) or background.shape != shape:
            got = background.shape if isinstance(background, np.ndarray) else type(background).__name__
            raise ValueError(f"background: expected an (H, W) array like the frame's {shape}, got {got}")
        g = make_grid(check_depth(background), k, make_grid(np.zeros(shape, np.float32), k).stride)
        plane = floor_plane(g, np.random.default_rng(0)) if self.target.view == "top" else None
        self._background = (weakref.ref(background), k, g, plane)
        return g, plane

    def detect(self, d: np.ndarray, k: Intrinsics, background: np.ndarray | None = None, learned: bool = True,
               second_look: bool = False) -> Detection:
        """Detection on a checked frame (float32 mm), with the background if any: with a verifier,
        its choice among the proposals (:mod:`infer.verify`; ``second_look``: see :meth:`verified`); else the
        learned detector's (:mod:`infer.centre_detector`) when the estimator has one; else (or not ``learned``)
        the geometric one's."""
        if not learned:
            return self.geometric(d, k, background)
        if self.verifier is not None:
            return self.verified(d, k, background, second_look)
        if self.centre is not None:
            return self.centre.detect(d, k, background)
        return self.geometric(d, k, background)

    def verified(self, d: np.ndarray, k: Intrinsics, background: np.ndarray | None = None,
                 second_look: bool = False) -> Detection:
        """The first of the heatmap's peaks, strongest first, that the verifier vouches for (its own
        threshold); only when none does, the geometric detector too and the verifier's choice among
        them all: the geometric blob either joins a peak (both agree: the lower threshold) or stands
        as one more candidate; when it vouches for none of them, :meth:`rescued` re-centres the likeliest
        on the pose network's estimate. When that too is refused, a top view with a ``background`` takes the
        geometric detector's blob of what moved, if it found one (its confidence: the blob's body-likeness); without
        one, with ``second_look`` and the run's :attr:`provisional` pair, the likeliest candidate at or above its
        threshold, a provisional detection that :meth:`estimate_batch` keeps only where the pose fits. With
        the empty view as background, the verifier's choice alone found 91.1% of the mouse's test_full frames
        and 32.1% of the held-out mazes', with the blob 93.9 and 95.3% (empty frames reported: 1 and 0 either
        way; mean over found 9.32 -> 10.10 and 12.88 -> 19.58 mm); the fish's 95.1 -> 97.4%, and its sequences
        with their median as background 94.9 -> 98.3%. Peaks are refined and judged one at a time, so a frame
        whose strongest peak is the object costs one refinement and one verifier call, not one per peak plus
        the geometric detector (several times the heatmap's cost)."""
        v = self.verifier
        heat: list[tuple[np.ndarray, Proposal]] = []
        probs: list[float] = []
        peaks = () if self.centre is None else self.centre.each_peak(d, k, background, v.cfg.top,  # each found when reached
                                                                     second=SECOND_CENTRES)
        surer = v.cfg.threshold + SECOND_MARGIN * (1 - v.cfg.threshold)  # what a peak's second centre must clear
        for score, c, second in peaks:
            joined = distinct(heat + self.refined(d, k, [Proposal(c, "heatmap", score)]), DISTINCT * self.cube_mm)
            if len(joined) == len(heat):  # empty, or the same candidate as an earlier peak
                continue
            p = float(v.probabilities(d, k, [joined[-1][0]])[0])
            if second and p < surer:  # a second look must be surer, and is no candidate otherwise
                continue
            heat = joined
            probs.append(p)
            if p >= v.cfg.threshold:
                return v.choose(d, k, heat, np.array(probs))
        geo = self.geometric(d, k, background)
        both = distinct(heat + self.refined(d, k, proposals(d, k, None, geo)), DISTINCT * self.cube_mm)
        if len(both) > len(heat):  # the geometric blob is a candidate of its own
            probs.append(float(v.probabilities(d, k, [both[-1][0]])[0]))
        chosen = v.choose(d, k, both, np.array(probs))
        if chosen.found:
            return chosen
        chosen = self.rescued(d, k, both, np.array(probs), chosen)
        moved = background is not None and self.target.view == "top" and geo.found
        if chosen.found or moved:
            return geo if moved and not chosen.found else chosen
        if not (second_look and self.provisional is not None and probs) or max(probs) < self.provisional.threshold:
            return chosen
        c, prop = both[int(np.argmax(probs))]
        return Detection(c, plane=prop.plane, score=float(max(probs)), provisional=True)

    def rescued(self, d: np.ndarray, k: Intrinsics, candidates: list[tuple[np.ndarray, Proposal]], probs: np.ndarray,
                refused: Detection) -> Detection:
        """The first of the :data:`RESCUE` likeliest ``candidates`` (their verifier ``probs``, at least
        :data:`RESCUE_MIN`) that the verifier vouches for once the cube is re-centred on the pose
        network's estimate there; else ``refused``, the verifier's "no object"."""
        v = self.verifier
        for j in np.argsort(-probs, kind="stable")[:RESCUE]:
            if probs[j] < RESCUE_MIN:
                break
            c, prop = candidates[j]
            kp = self.predict_batch([self.crop_at(d, k, c)], first=True)[0]
            centre = self.centred(d, k, kp.mean(0).astype(np.float64))  # where crop_at would crop, without the crop
            p = float(v.probabilities(d, k, [centre])[0])
            if p >= v.threshold_for(prop):
                return Detection(centre, plane=prop.plane, score=p, vouched=True)
        return refused

    def geometric(self, d: np.ndarray, k: Intrinsics, background: np.ndarray | None = None) -> Detection:
        """The geometric detector (:mod:`infer.detect`) on a checked frame, with the background's
        grid and floor plane made once per background array."""
        if background is None:
            return detect(d, k, self.target)
        g, plane = self.background_model(background, k, d.shape)
        return detect(d, k, self.target, g, plane)

    def refine(self, d: np.ndarray, k: Intrinsics, guess: np.ndarray, iters: int = 1,
               fit: Callable[[np.ndarray], Plane] = training_plane) -> np.ndarray | None:
        """The centre of the object's points in the cube at ``guess`` (3,) mm, as training's crops
        are centred; None when the cube holds no object points (``fit``: the floor's, see
        :func:`train.preprocess.floor_plane`)."""
        return refine_center(d, k, guess, self.cube_mm, self.cfg.gate_mm, self.floor, iters, fit=fit)

    def refined(self, d: np.ndarray, k: Intrinsics, props: list[Proposal]) -> list[tuple[np.ndarray, Proposal]]:
        """Proposals refined (:meth:`refine`), near-duplicates left out. One whose cube has no points in
        the floor band stays where it was proposed, as :meth:`crop_at` crops it, for the verifier to
        judge: a fish mid-water fills the ball that the bottom's plane is fitted in, so the band above
        that "floor" is empty (the fish's test_full frames: 3.5 points of found rate were lost so)."""
        out = []
        for p in props:
            c = self.refine(d, k, p.center)
            out.append((np.asarray(p.center, np.float64) if c is None else c, p))
        return distinct(out, DISTINCT * self.cube_mm)

    def centred(self, d: np.ndarray, k: Intrinsics, guess: np.ndarray, iters: int = 2,
                fit: Callable[[np.ndarray], Plane] = training_plane) -> np.ndarray:
        """``guess`` (3,) mm refined as training's crops are (:meth:`refine`, ``fit`` its floor's), or
        itself where the cube holds no object points."""
        refined = self.refine(d, k, guess, iters, fit)
        return np.asarray(guess, np.float64) if refined is None else refined

    def crop(self, d: np.ndarray, k: Intrinsics, centre: np.ndarray, plane: Plane | None = None) -> np.ndarray:
        """The network input of the cube at exactly ``centre`` (3,) mm (``plane``: the floor, fitted
        around the centre when None)."""
        return object_crop(d, k, centre, self.cube_mm, self.cfg.model_px, self.floor, fit=training_plane, plane=plane)

    def crop_at(self, d: np.ndarray, k: Intrinsics, guess: np.ndarray, plane: Plane | None = None,
                iters: int = 2) -> tuple[np.ndarray, np.ndarray]:
        """(network input, centre) of the cube at ``guess`` (3,) mm refined as training's crops are
        (the same pixels); ``plane`` and fewer ``iters``: a faster first pass, the floor fitted once."""
        fit = Remembered()
        c = self.centred(d, k, guess, iters, fit)
        return self.crop(d, k, c, plane if plane is not None else fit.last), c

    def prepare(self, depth: np.ndarray, intrinsics, background: np.ndarray | None = None,
                at: np.ndarray | None = None,
                learned: bool = True) -> tuple[np.ndarray, np.ndarray, Detection, np.ndarray, Intrinsics] | Estimate:
        """(network input (R, R), centre, detection, checked frame, intrinsics) of a frame, or an
        Estimate saying why there is none; ``at`` (3,) mm: crop there instead of detecting."""
        d = check_depth(depth)
        k = as_intrinsics(intrinsics, d.shape)
        if not (d > 0).any():
            return Estimate(None, reason="all-zero frame: no depth at all")
        if at is not None:
            plane = floor_plane(make_grid(d, k), np.random.default_rng(0)) if self.target.view == "top" else None
            det = Detection(np.asarray(at, np.float64), plane=plane)
        else:
            det = self.detect(d, k, background, learned, second_look=True)
        if not det.found:
            return Estimate(None, reason=det.reason)
        return (*self.crop_at(d, k, det.center, det.plane, iters=1), det, d, k)

    def recrop(self, d: np.ndarray, k: Intrinsics, keypoints: np.ndarray,
               rule: recentring.Recentring | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(network input, centre) of a re-centring pass around an estimate's keypoints (T, 3) mm, by
        the run's :class:`infer.recentring.Recentring` (or ``rule``)."""
        rule = rule or self.recentring
        fit = Remembered()
        centre = rule.around(keypoints.mean(0).astype(np.float64), lambda c, n: self.refine(d, k, c, n, fit))
        return self.crop(d, k, centre, fit.last), centre

    def crop_around(self, depth: np.ndarray, intrinsics, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(network input, centre) of the cube around an estimate's keypoint centroid, refined as
        training's crops are around the true centroid."""
        d = check_depth(depth)
        return self.crop_at(d, as_intrinsics(intrinsics, d.shape), keypoints.mean(0).astype(np.float64))

    def rule_for(self, det: Detection, given: bool = False) -> recentring.Recentring:
        """The re-centring rule of a frame's start: the run's (:attr:`recentring`), unless it was chosen on
        starts a verifier vouched for and this one's was not (a geometric detection, a blob of what moved:
        then :attr:`rough`, chosen over near starts and far ones); a centre the caller ``given`` is good."""
        return self.rough if self.vouched_starts and not (given or det.vouched) else self.recentring

    def recentred(self, frames: list[tuple[np.ndarray, Intrinsics]], crops: list[tuple[np.ndarray, np.ndarray]],
                  rules: list[recentring.Recentring] | None = None,
                  para_first: bool = True) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray, list[np.ndarray] | None]:
        """From each frame's first crop (network input, centre), the network and its rule's re-centring
        passes (:meth:`recrop`; ``rules`` per frame, default the run's; their passes, or the estimator's
        ``recentre`` when given); a frame's pass is its last once its crop moved less than the rule's
        ``settle`` share of the cube from the one before (:class:`infer.recentring.Recentring`), and only a
        last pass runs the whole network when ``para_first``. Returns the final crops, their keypoints
        (B, T, 3) mm, and each frame's estimate of the pass before (None without passes)."""
        rules = rules or [self.recentring] * len(crops)
        passes = [rule.passes if self._recentre is None else self._recentre for rule in rules]
        kps = list(self.predict_batch(crops, first=para_first and max(passes) > 0))
        if max(passes) == 0:
            return crops, np.stack(kps), None
        crops, first, active = list(crops), [None] * len(crops), list(range(len(crops)))
        for r in range(max(passes)):
            new = {j: self.recrop(*frames[j], kps[j], rules[j]) for j in active}
            last = [j for j in active if r == passes[j] - 1
                    or np.linalg.norm(new[j][1] - crops[j][1]) < rules[j].settle * self.cube_mm]
            done = set(last)
            more = [j for j in active if j not in done]
            for group, para in ((last, False), (more, para_first)):
                if group:
                    got = self.predict_batch([new[j] for j in group], first=para)
                    for j, kp in zip(group, got, strict=True):
                        first[j], kps[j], crops[j] = kps[j], kp, new[j]
            active = more
            if not active:
                break
        return crops, np.stack(kps), first

    def fit(self, d: np.ndarray, k: Intrinsics, keypoints: np.ndarray, first: np.ndarray | None) -> float:
        """How well keypoints (T, 3) mm (and the pass before's ``first``) explain the cube's points
        (:func:`infer.confidence.confidence`), the floor fitted under their centroid (top view) as training's is."""
        plane = None
        if self.target.view == "top":
            fitted = Remembered()
            self.centred(d, k, keypoints.mean(0).astype(np.float64), 1, fitted)
            plane = fitted.last
        return confidence(d, k, keypoints, first, self.skel.parents, self.target, plane).value

    def second_look(self, keypoints: np.ndarray, centre: np.ndarray, p: float, fit: float) -> Estimate:
        """A provisional detection's estimate (the verifier's probability ``p``, the pose's ``fit``): kept
        where the fit reaches the run's least (:attr:`provisional`), else not found with both figures."""
        least = 1.0 if self.provisional is None else self.provisional.min_fit
        if fit < least:
            return Estimate(None, reason=f"the verifier's likeliest candidate ({p:.2f}) is under its threshold and the pose "
                                         f"there explains too little of the cube (fit {fit:.3f}, {least:g} wanted): "
                                         f"no object", fit=fit)
        return Estimate(keypoints.astype(np.float32), centre, confidence=p, fit=fit)

    def estimate(self, depth: np.ndarray, intrinsics, background: np.ndarray | None = None,
                 at: np.ndarray | None = None) -> Estimate:
        """One full frame (H, W) in mm (uint16 or float) -> Estimate; ``background``: (H, W) mm of
        the same camera without the object (:func:`infer.detect.build_background`), or None;
        ``at``: a centre (3,) mm to crop around instead of detecting."""
        return self.estimate_batch([depth], [intrinsics], background, None if at is None else [at])[0]

    def estimate_batch(self, depths: Sequence[np.ndarray], intrinsics: Sequence,
                       background: np.ndarray | Sequence[np.ndarray | None] | None = None,
                       at: Sequence[np.ndarray | None] | None = None, learned: bool = True,
                       para_first: bool = True) -> list[Estimate]:
        """Many frames at once: detection per frame, one network pass for all found objects, then
        ``recentre`` passes, each cropping again around the last estimate (:meth:`recrop`), then
        a confidence per estimate. ``background``: one (H, W) for every frame, or one per frame;
        ``at``: per frame a centre (3,) mm to crop around instead of detecting, or None;
        ``learned``: False for the geometric detector alone (:meth:`detect`); ``para_first``: a seq
        run's passes before the last are its para alone (:class:`ParaPass`; the tracker's estimates,
        whose speed does not need it, keep the whole network). With a verifier the confidence is its
        probability: the detection's own, or at the final crop's centre."""
        n = len(depths)
        bgs = list(background) if isinstance(background, (list, tuple)) else [background] * n
        ats = [None] * n if at is None else list(at)
        for what, got in (("intrinsics", len(intrinsics)), ("backgrounds", len(bgs)), ("centres", len(ats))):
            if got != n:
                raise ValueError(f"estimate_batch: {n} frames but {got} {what}")
        prepared = [self.prepare(*args, learned=learned) for args in zip(depths, intrinsics, bgs, ats, strict=True)]
        found = [i for i, p in enumerate(prepared) if not isinstance(p, Estimate)]
        out: list[Estimate] = [p if isinstance(p, Estimate) else Estimate(None) for p in prepared]
        if not found:
            return out
        frames = {i: prepared[i][3:] for i in found}
        rules = [self.rule_for(prepared[i][2], ats[i] is not None) for i in found]
        crops, kps, first = self.recentred([frames[i] for i in found], [prepared[i][:2] for i in found], rules, para_first)
        for j, i in enumerate(found):
            det, plane = prepared[i][2], prepared[i][2].plane
            if det.provisional:  # a second look (infer.provisional): the pose must explain the cube's points
                fit = self.fit(*frames[i], kps[j], None if first is None else first[j])
                out[i] = self.second_look(kps[j], crops[j][1], det.score, fit)
                continue
            if self.verifier is not None:  # how likely the cube holds the object: the detection's, or at the crop
                by_verifier = ats[i] is None and learned
                value = prepared[i][2].score if by_verifier else float(self.verifier.probabilities(*frames[i], [crops[j][1]])[0])
            else:
                value = confidence(*frames[i], kps[j], None if first is None else first[j], self.skel.parents, self.target, plane).value
            out[i] = Estimate(kps[j].astype(np.float32), crops[j][1], confidence=value)
        return out
