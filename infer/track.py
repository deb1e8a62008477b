"""Pose through a whole recording: chunks of frames, a background model, batched crops and network.

Per chunk of N frames (all steps batched or vectorised over the chunk):

1. foreground: pixels nearer than the recording's background (per-pixel median of sampled frames)
   by ``fg_mm``, on every ``stride``-th pixel; its blobs per frame;
2. association: frame t takes the blob nearest frame t-1's estimate (within ``max_jump`` cubes),
   else the largest; no blob: not found (the object left), or the estimator's own detection when
   there is no background;
3. crop at the blob's refined centre of mass (training's centring: floor-band or depth-gated points
   in the cube), with the floor plane fitted on the frame as training's crops are (once per image cell);
4. one network pass for the chunk, then ``TrackSettings.recentre`` passes (the run's by default) cropping around each estimate's
   keypoint centroid (as :meth:`PoseEstimator.estimate_batch`; a frame leaves them once its crop settles, by the run's rule);
5. confidence: the fraction of keypoints that project onto foreground at their own depth; with a
   verifier (:mod:`infer.verify`), its probability that the cube holds the object where that is
   low (a fish too slow to leave the background), and its veto where a confident blob is clutter;
6. frames not found are estimated again at the last found frame's centre (one batch, kept where
   the verifier vouches), then by the estimator's per-frame detection, and stay not found unless
   that is confident (or verified).

Without a foreground to follow (front views, where a hand stays put in front of a body in the
background, or no background) and with a verifier, the centre is chained from frame to frame
instead (by the shift of the object's centre of mass in the cube, :meth:`Tracker._chain`), every estimate is verified, and the
estimator's detection runs only where the verifier rejects one or the object is away.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

import cv2
import numpy as np
import torch

from infer.estimator import PoseEstimator, check_depth, training_plane
from infer.foreground import Foreground, back_project, build_background
from infer.readers import Recording
from infer.session import SessionMeta, SessionWriter
from synth.camera import Intrinsics, project
from train.data import floor_of
from train.preprocess import crop_normalized, floor_plane

NOT_FOUND, TRACKED, DETECTED = 0, 1, 2
CHAIN_WINDOW = 16  # chained centres (no foreground to follow): the first window's frames, doubled up to the chunk while
# the verifier accepts every estimate (a batch of 128 runs seq twice as fast per frame), back to this after a rejection,
# which redoes the window's frames after it


def _moved(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance (mm) between two sets of keypoints (T, 3)."""
    return float(np.linalg.norm(a - b, axis=-1).mean())


def _off(keypoints: np.ndarray, refs: tuple[np.ndarray, ...]) -> float:
    """How far (mm, :func:`_moved`) keypoints (T, 3) lie from the nearest of the expected ``refs``."""
    return min(_moved(keypoints, r) for r in refs)


def _adopt(out: dict[str, np.ndarray], scratch: dict[str, np.ndarray], idx: np.ndarray) -> None:
    """Frames ``idx`` of ``scratch`` (:meth:`Tracker._estimated_apart`) into ``out``, as tracked estimates."""
    for key in out:
        out[key][idx] = scratch[key][idx]
    out["source"][idx] = TRACKED


def padded_size(n: int, chunk: int) -> int:
    """The batch size ``n`` frames are padded to for traced graphs: the next power of two, at most the
    chunk's size. A few traced graphs (and their oneDNN kernels) serve every batch, and padding costs under 2x:
    padded to the window's 32, the hand's typical window of 7 frames cost 4.6x its own."""
    return max(n, min(1 << max(n - 1, 0).bit_length(), chunk))


@dataclass(frozen=True)
class TrackSettings:
    """How the tracker finds and follows the object (saved with the session)."""

    chunk: int = 128  # frames per batch and per atomically written chunk
    fg_mm: float = 10.0  # foreground: this much nearer than the background (at least) ...
    noise_k: float = 3.0  # ... or this many times the pixel's noise ...
    fg_max_mm: float = 25.0  # ... but never more
    stride: int = 0  # foreground mask on every stride-th pixel (0: the cube spans at least 24 of them, at most every 4th)
    min_area: float = 0.02  # smallest blob, fraction of the cube's image area at the blob's depth
    min_density: float = 0.35  # a blob's foreground over its pixels grown by one: speckle is sparse, a body is not
    max_jump: float = 0.5  # cubes: a blob farther than this from frame t-1's estimate is another object
    min_confidence: float = 0.5
    veto: float = 0.1  # with a verifier: a foreground-confident estimate it gives less than this is not the object
    keep_confidence: float = 0.3  # a lone weaker frame inside a track is kept
    still_gap: int = 3  # frames: a still object is compared with its last found frame up to this far back
    min_run: int = 2  # frames: a shorter run of found frames between lost ones is dropped
    redetect_every: int = 4  # frames: in a run of weak estimates, the estimator's detection on every this-th
    max_step: float = 0.15  # cubes a frame: a found estimate that moved farther from the last found one is checked
    conf_tol: float = 0.25  # cubes: a keypoint is on the object when foreground lies this near its depth
    background_frames: int = 32
    background_quantile: float = 0.8  # the farther surface where the object was away for over a fifth of the frames
    refine_stride: int = 2  # every this-th pixel of the cube's window makes the centre of mass
    # re-centring passes per estimate by the run's rule (infer.recentring); None: the run's number too (PoseEstimator.recentre).
    # The bench's runs of 2026-12-24 (crops 10% partly out of view), tracked raw with 1 / 2 / 3 passes: the mouse's sequences
    # 4.91 / 3.11 / 2.92 mm (its single frames 2.82), its recording 3.82 / 3.62 / 3.58 (3.53); the fish's sequences 1.51 / 1.20
    # with 98.3 / 100% found, its recording 1.14 / 1.14. The runs before them gained less from 3 passes (the mouse's recording
    # 3.24 -> 3.20, its sequences 3.84 -> 3.29; the fish's sequences 1.27 -> 1.39 with 2) at about 0.65x the speed
    recentre: int | None = None
    background: bool = True  # False: the estimator's detection on every frame (an object that never moves)
    twists: bool = True  # also store para's twists (one more pass of its trunk)
    threads: int = 1  # torch intra-op threads: batches are small, and OpenMP spin-waits on a busy machine


class Timer:
    """Seconds spent per named stage."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t = time.perf_counter()
        yield
        self.seconds[stage] += time.perf_counter() - t


class Tracker:
    """Tracks one object through chunks; ``center`` (3,) mm is the last found estimate's (NaN: never found)."""

    def __init__(self, est: PoseEstimator, k: Intrinsics, background: np.ndarray | None, settings: TrackSettings = TrackSettings(),
                 noise: np.ndarray | None = None):
        self.est, self.k, self.bg, self.s = est, k, background, passes_of(settings, est)
        self.cube, self.floor = est.cube_mm, floor_of(est.cfg)
        self.gate = est.cfg.gate_mm if est.cfg.gate_mm > 0 else self.cube / 2
        self.center = np.full(3, np.nan)
        self.frame_planes: dict[tuple[int, int, int], tuple[np.ndarray, float] | None] = {}  # this chunk's
        self.bg_planes: dict[tuple[int, int], tuple[np.ndarray, float] | None] = {}
        self.timer = Timer()
        self.masks: np.ndarray | None = None  # the chunk's clean foreground (n, h, w), for confidence
        self.still = np.zeros(0, bool)  # per frame of the chunk: its guess is the last centre (no blob left)
        self.verified = np.zeros(0, bool)
        self.prev: tuple[np.ndarray, np.ndarray] | None = None  # the last chunk's last frame and its keypoints (NaN: lost)
        self.velocity = np.zeros(3)  # mm a frame of the keypoint centroid where the last chunk ended on a plausible frame
        self.fg = None if background is None else Foreground(
            k, self.cube, background, noise, settings.stride, settings.fg_mm, settings.noise_k, settings.fg_max_mm,
            settings.min_area, settings.min_density)
        self.stride = self.fg.stride if self.fg is not None else 1
        self.still_tol = self.fg.still_tol if self.fg is not None else 4.0
        self.twists = settings.twists and type(est.model).__name__ == "Para"

    # -- detection and association -------------------------------------------------------------
    def blob_guess(self, depth: np.ndarray, labels: np.ndarray, keep: list[tuple[int, np.ndarray, float]],
                   last: np.ndarray) -> tuple[np.ndarray | None, bool]:
        """(centre of mass (3,) mm or None, jumped): of the blob nearest ``last`` (within ``max_jump``
        cubes), else of the largest (a top view) or the nearest to the camera (a front view); ``jumped``
        when a ``last`` was given and no blob lay within reach of it."""
        jumped = False
        if not keep:
            return None, jumped
        s = self.stride
        if self.floor is None:  # a front view: the object is the nearest thing (training's depth gate)
            j = min(keep, key=lambda b: b[2])[0]
        else:
            areas = {j: int((labels == j).sum()) for j, _, _ in keep}
            j = max(areas, key=areas.get)
        if np.isfinite(last).all():
            uv = project(self.k, last) / s
            jump = self.s.max_jump * self.k.fx * self.cube / last[2] / s  # ds px at the last estimate's depth
            dist = {i: float(np.hypot(*(c - uv))) for i, c, _ in keep}
            near = min(dist, key=dist.get)
            jumped = dist[near] > jump
            if not jumped:
                j = near
        v, u = np.nonzero(labels == j)
        z = depth[v * s, u * s].astype(np.float64)
        ok = z > 0
        return back_project(self.k, u[ok] * s, v[ok] * s, z[ok]).mean(0), jumped

    # -- centring and crops --------------------------------------------------------------------
    def plane(self, depth: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The floor plane near ``c`` as training's crops fit it, on the frame itself (the object in
        it), once per frame and 32-px image cell. Not the background's cleaner floor: training's fit
        tilts where the body fills the ball, the network learned on those crops, and a mouse tracked on
        the background's planes was 7.12 mm off against 4.47 per frame on a 600-frame recording."""
        if self.floor is None:
            return None
        u, v = project(self.k, c)
        memo = (depth.__array_interface__["data"][0], int(u // 32), int(v // 32))
        if memo not in self.frame_planes:
            self.frame_planes[memo] = floor_plane(depth, self.k, c, self.cube, training_plane)
        return self.frame_planes[memo]

    def floor_near(self, depth: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The floor itself near ``c``, for telling a body from the floor: the background's plane per
        32-px image cell (fitted around the background's surface at the cell's centre pixel, whatever
        the frames before: a resumed run finds the same), else the frame's own (:meth:`plane`)."""
        if self.floor is None:
            return None
        if self.bg is None:
            return self.plane(depth, c)
        u, v = project(self.k, c)
        key = (int(u // 32), int(v // 32))
        if key not in self.bg_planes:
            uc, vc = min(max(key[0] * 32 + 16, 0), self.k.width - 1), min(max(key[1] * 32 + 16, 0), self.k.height - 1)
            z = float(self.bg[vc, uc])
            at = back_project(self.k, np.array([uc], np.float64), np.array([vc], np.float64), np.array([z]))[0]
            self.bg_planes[key] = floor_plane(self.bg, self.k, at, self.cube, training_plane) if z > 0 else None
        return self.bg_planes[key] if self.bg_planes[key] is not None else self.plane(depth, c)

    def refine(self, depth: np.ndarray, c: np.ndarray, iters: int = 2) -> np.ndarray:
        """Centre of mass of the object's points in the cube around ``c`` (training's centring:
        points in the floor band, or within the depth gate of the nearest), iterated; on every
        ``refine_stride``-th pixel of the cube's window (coarser when the window is over 128 px)."""
        k, half = self.k, self.cube / 2
        for _ in range(iters):
            size = k.fx * self.cube / c[2]
            st = max(self.s.refine_stride, int(size // 64))
            u, v = project(k, c)
            u0, v0 = max(int(u - size / 2), 0), max(int(v - size / 2), 0)
            win = depth[v0 : max(int(v + size / 2) + 1, v0) : st, u0 : max(int(u + size / 2) + 1, u0) : st]
            near = (win > 0) & (np.abs(win.astype(np.float32) - np.float32(c[2])) < half)
            vv, uu = np.divmod(np.flatnonzero(near), near.shape[1])  # np.nonzero's (rows, cols), in less than half its time
            if len(vv) < 10:
                return c
            pts = back_project(k, (uu * st + u0).astype(np.float32), (vv * st + v0).astype(np.float32), win[vv, uu].astype(np.float32))
            rel = pts - c.astype(np.float32)
            pts = pts[np.einsum("ij,ij->i", rel, rel) < (self.cube / 3) ** 2]
            if len(pts) < 10:
                return c
            if self.floor is None:
                pts = pts[pts[:, 2] <= np.percentile(pts[:, 2], 2) + self.gate]
            else:
                pl = self.plane(depth, c)
                if pl is not None:
                    h = pts @ pl[0].astype(np.float32) - np.float32(pl[1])
                    pts = pts[(h > self.floor[0]) & (h < self.floor[1])]
            if len(pts) < 10:
                return c
            c = pts.mean(0, dtype=np.float64)
        return c

    def crop(self, depth: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The network input (R, R) at centre ``c``, as training's (walls above the floor band
        removed): :func:`crop_normalized` on the window around the cube's square only, with its
        shifted intrinsics (the same pixels, without converting the whole frame)."""
        k, px = self.k, self.est.cfg.model_px
        size = k.fx * self.cube / c[2]
        u, v = project(k, c)
        u0, v0 = max(int(u - size / 2) - 2, 0), max(int(v - size / 2) - 2, 0)
        u1, v1 = min(int(u + size / 2) + 3, k.width), min(int(v + size / 2) + 3, k.height)
        if u1 <= u0 or v1 <= v0:
            return np.ones((px, px), np.float32)
        kw = Intrinsics(k.fx, k.fy, k.cx - u0, k.cy - v0, u1 - u0, v1 - v0)
        win = depth[v0:v1, u0:u1]
        if self.floor is None:
            return crop_normalized(win, kw, c, self.cube, px)[0]
        plane = self.plane(depth, c)
        return crop_normalized(win, kw, c, self.cube, px, plane, None if plane is None else self.floor[1])[0]

    def _padded(self, images: np.ndarray, centers: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """The batch padded to :func:`padded_size` where the network runs as traced graphs (one per
        batch size); ONNX Runtime takes any batch size (:mod:`infer.runtime`), unpadded."""
        pad = padded_size(len(images), self.s.chunk) - len(images) if self.est.net.per_shape else 0
        img = torch.from_numpy(np.concatenate([images, np.ones((pad, *images.shape[1:]), np.float32)]))[:, None]
        cen = torch.from_numpy(np.concatenate([centers, np.tile([[0, 0, 1000.0]], (pad, 1))]).astype(np.float32))
        return img, cen

    def network(self, images: np.ndarray, centers: np.ndarray) -> np.ndarray:
        """Crops (B, R, R) and centres (B, 3) mm -> keypoints (B, T, 3) mm."""
        return self.est.predict_crops(*self._padded(images, centers))[: len(images)]

    def para_twists(self, images: np.ndarray) -> np.ndarray:
        """para's twists (B, T, 6) of crops (B, R, R): about the home frame's origin, translation in
        cube / 2 units (:meth:`train.models.Para.twists`)."""
        img, _ = self._padded(images, np.zeros((len(images), 3)))
        with torch.no_grad():
            return self.est.model.twists(img)[: len(images)].numpy()

    # -- confidence ----------------------------------------------------------------------------
    def confidence(self, frames: np.ndarray, idx: np.ndarray, kps: np.ndarray, centers: np.ndarray | None = None) -> np.ndarray:
        """(n,) fraction of each estimate's keypoints (n, T, 3), of frames ``idx`` (n,) of the chunk,
        near which the object is seen at the keypoint's depth (within ``conf_tol`` cubes): a pixel of a
        kept foreground blob (the chunk's strided clean foreground; 3x3 around it; or, in a top view, a
        pixel in the floor band above the floor plane at ``centers``) or, without a background, any
        depth (5x5). Frames are indexed, not copied (a chunk of 1024x1024 frames is 256 MB)."""
        masks = self.masks
        h, w = frames.shape[1:]
        uv = np.round(project(self.k, kps.astype(np.float64))).astype(int)  # (n, T, 2)
        inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
        if masks is None:
            off, step = np.arange(-2, 3), 1
        else:
            s = self.stride
            off, step = np.arange(-1, 2) * s, s
            uv = (uv // s) * s
        uu = np.clip(uv[..., 0, None, None] + off[None, :], 0, (w - 1) // step * step)  # (n, T, 1, m)
        vv = np.clip(uv[..., 1, None, None] + off[:, None], 0, (h - 1) // step * step)  # (n, T, m, 1)
        rows = np.asarray(idx)[:, None, None, None]
        d = frames[rows, vv, uu].astype(np.float32)
        ok = (d > 0) & (np.abs(d - kps[..., 2, None, None]) < self.s.conf_tol * self.cube)
        if masks is not None:
            seen = masks[rows, vv // step, uu // step]
            if self.floor is not None and centers is not None:  # or in the floor band: a still body is in the background
                seen |= self.in_band(frames, idx, centers, uu, vv, d)
            ok &= seen
        return (ok.any((-1, -2)) & inside).mean(-1)

    def in_band(self, frames: np.ndarray, idx: np.ndarray, centers: np.ndarray, uu: np.ndarray, vv: np.ndarray,
                d: np.ndarray) -> np.ndarray:
        """Whether pixels (uu, vv) at depths ``d`` (n, T, m, m) of frames ``idx`` (n,) lie in the floor
        band above the floor plane at that frame's centre (n, 3): object, not floor (above it by more
        than 3 sigma of the image's typical noise; a pixel's own spread is wide where the object moved)
        and not wall top."""
        out = np.zeros(d.shape, bool)
        for i, (f, c) in enumerate(zip(idx, centers, strict=True)):
            pl = self.floor_near(frames[f], c) if np.isfinite(c).all() else None
            if pl is None:
                continue
            pts = back_project(self.k, uu[i].astype(np.float32), vv[i].astype(np.float32), d[i])
            h = pts @ pl[0].astype(np.float32) - np.float32(pl[1])
            out[i] = (d[i] > 0) & (h > max(self.floor[0], self.still_tol)) & (h < self.floor[1])
        return out

    # -- one chunk -----------------------------------------------------------------------------
    def track_chunk(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """Frames (n, H, W) uint16 -> per-frame found, source, confidence, center (n, 3), keypoints (n, T, 3)."""
        n, t = len(frames), len(self.est.skel.keypoints)
        out = {"found": np.zeros(n, bool), "source": np.zeros(n, np.int8), "confidence": np.zeros(n, np.float32),
               "center": np.full((n, 3), np.nan, np.float32), "keypoints_raw": np.full((n, t, 3), np.nan, np.float32)}
        if self.twists:
            out["twists"] = np.full((n, t, 6), np.nan, np.float32)
        self.frame_planes.clear()
        self.verified = np.zeros(n, bool)  # per frame: the verifier said the estimate's cube holds the object
        self.still = np.zeros(n, bool)
        if self.chained:
            self._track_chained(frames, out)
        else:
            self._track_foreground(frames, out)
        self._bridge(out)
        self._drop_short_runs(out)
        out["keypoints_raw"][~out["found"]] = np.nan
        if "twists" in out:
            out["twists"][~out["found"]] = np.nan
        self.prev = (frames[-1].copy(), out["keypoints_raw"][-1].copy())
        found = np.flatnonzero(out["found"])
        if len(found):  # kept while lost: an object that stopped in the background is looked for where it was
            self.center = out["keypoints_raw"][found[-1]].mean(0).astype(np.float64)
        return out

    @property
    def chained(self) -> bool:
        """No foreground to follow (a front view: a hand stays put in front of a body, in the
        background; or no background at all) but a verifier to vouch for each estimate: the centre
        is followed from frame to frame (:meth:`_chain`), the verifier checks every estimate."""
        return (self.bg is None or self.floor is None) and self.est.verifier is not None

    def _chain(self, frames: np.ndarray, last: np.ndarray, before: np.ndarray | None) -> np.ndarray:
        """(n, 3) mm: per frame the centre of mass of the object's points in the cube at the previous
        frame's centre (``last`` for the first), a mean-shift step; in a front view, the previous
        centre moved by how far that centre of mass moved since the previous frame (``before`` for
        the first; None: a mean-shift step). The shift, as the nearest surface's centre of mass lies
        down the forearm: a mean-shift chain slid 90 mm off the hand's keypoints in 16 frames. A top
        view's floor band holds the body alone, whose centre of mass pulls the chain back to it."""
        out = []
        for d in frames:
            moved = self.refine(d, last, iters=1)
            shift = self.floor is None and before is not None
            last = last + moved - self.refine(before, last, iters=1) if shift else moved
            out.append(last)
            before = d
        return np.stack(out)

    def _track_chained(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """In windows of :data:`CHAIN_WINDOW` frames: centres chained from the last found estimate,
        one batched network pass, every estimate checked by the verifier (windows widen while it
        accepts them all); at the first it rejects, the estimator's detection, and the chain starts
        again at the frame it found the object in (or the next detection's while the object is away).
        A detection's frame is estimated in its window's batch; should the verifier reject it there,
        the detection's own estimate stands (:meth:`_detect_at`)."""
        n, i, last, w, lost, found_at = len(frames), 0, self.center, CHAIN_WINDOW, 0, -1
        while i < n:
            if not np.isfinite(last).all():  # lost: detection on every redetect_every-th frame ...
                if lost % self.s.redetect_every == 0:
                    with self.timer("detect"):
                        last = self._detect_at(frames, i, out) if found_at == i else self._detect_centre(frames, i)
                    if np.isfinite(last).all() and lost:  # ... and, once found, the frames skipped before it
                        self._backfill(frames, i, min(lost, self.s.redetect_every - 1), last, out)
                    if np.isfinite(last).all() and found_at != i:  # the chain starts at the detection's frame
                        lost, found_at = 0, i
                        continue
                lost = 0 if np.isfinite(last).all() else lost + 1
                i += 1
                continue
            idx = np.arange(i, min(i + w, n))
            with self.timer("crop"):
                guesses = self._chain(frames[i : idx[-1] + 1], last, self._frame_before(frames, i, out))
            with self.timer("verify"):  # the window ends before the first chained centre the verifier rejects
                rejected = self.est.verifier.probabilities_in([frames[j] for j in idx], self.k, guesses) < self.est.verifier.cfg.threshold
            cut = int(np.argmax(rejected)) if rejected.any() else len(idx)
            if cut == 0:
                last = np.full(3, np.nan)
                continue
            idx, guesses = idx[:cut], guesses[:cut]
            self._estimate(frames, idx, guesses, out)
            if idx[0] == found_at and out["found"][found_at]:
                out["source"][found_at] = DETECTED
            bad = idx[~out["found"][idx]]
            broke = len(bad) > 0 or rejected.any()
            i = int(bad[0]) if len(bad) else int(idx[-1]) + 1  # frames after a rejected one are done again
            last = np.full(3, np.nan) if broke else out["keypoints_raw"][idx[-1]].mean(0).astype(np.float64)
            w = CHAIN_WINDOW if broke else min(2 * w, self.s.chunk)  # wider while the chain holds

    def _frame_before(self, frames: np.ndarray, i: int, out: dict[str, np.ndarray]) -> np.ndarray | None:
        """The frame before frame ``i`` when the object was found there (this chunk's, or the last
        chunk's last), else None."""
        if i > 0:
            return frames[i - 1] if out["found"][i - 1] else None
        return self.prev[0] if self.prev is not None and np.isfinite(self.prev[1]).all() else None

    def _backfill(self, frames: np.ndarray, i: int, m: int, center: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """Frames i-m .. i-1, skipped while the object was away, chained backwards from frame i's
        centre and kept where the verifier vouches (the object came back before it was detected)."""
        idx = np.arange(i - 1, i - 1 - m, -1)
        if not len(idx):
            return
        with self.timer("crop"):
            guesses = self._chain(frames[idx], center, frames[i])
        self._estimate(frames, idx, guesses, out)

    def _detect_centre(self, frames: np.ndarray, i: int) -> np.ndarray:
        """The estimator's detection alone on frame ``i``: the centre (3,) mm it found the object at,
        NaN when it found none (the network runs in the chain's next window, batched)."""
        det = self.est.detect(check_depth(frames[i]), self.k, self.bg)
        return np.asarray(det.center, np.float64) if det.found else np.full(3, np.nan)

    def _detect_at(self, frames: np.ndarray, i: int, out: dict[str, np.ndarray]) -> np.ndarray:
        """The estimator's detection and estimate for frame ``i`` into ``out``; its keypoints'
        centroid (3,) mm, NaN when it found no object."""
        r = self.est.estimate_batch([frames[i]], [self.k], background=self.bg, para_first=False)[0]
        out["found"][i], out["source"][i] = r.found, DETECTED if r.found else NOT_FOUND
        out["confidence"][i] = r.confidence if r.found else 0.0
        out["keypoints_raw"][i] = r.keypoints if r.found else np.nan
        out["center"][i] = r.center if r.found else np.nan
        return r.keypoints.mean(0).astype(np.float64) if r.found else np.full(3, np.nan)

    def _track_foreground(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """Foreground blobs associated frame to frame, one batched estimate, then still frames
        resolved and weak ones detected again."""
        with self.timer("detect"):
            guesses = self._guesses(frames)
        idx = np.array([i for i, g in enumerate(guesses) if g is not None], int)
        if len(idx):
            self._estimate(frames, idx, np.stack([guesses[i] for i in idx]), out)
        with self.timer("confidence"):
            self._resolve_still(frames, out)
        self._retry_at_last(frames, out)
        with self.timer("detect"):
            self._redetect(frames, out)
            self._check_jumps(frames, out)

    def _check_jumps(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """Top views, in order: a found estimate whose keypoints lie more than ``max_step`` cubes a frame both from the
        last plausible found frame's (at most ``still_gap`` back) and from where that frame's velocity (from the
        plausible frame before it) would have taken them is checked by :meth:`_recheck`. A blob of what moved can be
        part of a body (the head of a mouse that sits still otherwise), and a crop centred there gave estimates 40-70 mm
        off, each the next frame's start, while per-frame detection was within 3 mm (but for a few frames, 60-70 mm
        off); a mouse moves under 0.15 cube a frame at 30 fps, a fish in a burst faster. Not front views: tracked there
        without a verifier, the estimator's own detection is the nearest surface (the hand's body or forearm, 220 mm
        off on the bench's sequences), and checked against it the hand's tracked error went from 44.8 to 92.4 mm."""
        if self.floor is None:
            return
        last_i, last = (-1, self.prev[1]) if self.prev is not None else (0, None)
        velocity = self.velocity
        for i in np.flatnonzero(out["found"]):
            gap = i - last_i
            if last is not None and np.isfinite(last).all() and gap <= self.s.still_gap:
                refs = (last, last + velocity * gap)
                limit = self.s.max_step * self.cube * gap
                if _off(out["keypoints_raw"][i], refs) > limit and not self._recheck(frames, i, refs, limit, out):
                    continue  # still implausible: not the reference for the frames after it
                velocity = (out["keypoints_raw"][i].mean(0) - last.mean(0)).astype(np.float64) / gap
            else:
                velocity = np.zeros(3)
            last_i, last = i, out["keypoints_raw"][i]
        self.velocity = velocity if last_i == len(frames) - 1 else np.zeros(3)

    def _recheck(self, frames: np.ndarray, i: int, refs: tuple[np.ndarray, ...], limit: float,
                 out: dict[str, np.ndarray]) -> bool:
        """Whether frame ``i``'s estimate, more than ``limit`` mm from each of the expected keypoints ``refs`` (the last
        plausible frame's, then moved on at its velocity), is plausible once replaced by the nearest to them
        (:func:`_off`) of: itself, the estimator's own estimate of the frame alone, and one at the last frame's centroid
        (vouched for by the verifier where there is one). Not taken as a move where that estimate agrees with the
        tracked one: on the mouse's sequences both were wrong together (tracked 3.84 -> 9.93 mm). A cut in a recording
        (the bench's repeated sequence) is re-estimated for ``still_gap`` frames."""
        r = self.est.estimate_batch([frames[i]], [self.k], para_first=False)[0]
        best = _off(out["keypoints_raw"][i], refs)
        if r.found and (off := _off(r.keypoints, refs)) < best:
            best = off
            self._take(frames, out, i, r, max(r.confidence, out["confidence"][i]))
        idx = np.array([i])
        scratch = self._estimated_apart(frames, idx, refs[0].mean(0, keepdims=True).astype(np.float64), out)
        if scratch["found"][i] and (off := _off(scratch["keypoints_raw"][i], refs)) < best:
            best = off
            _adopt(out, scratch, idx)
        return best <= limit

    def _estimated_apart(self, frames: np.ndarray, idx: np.ndarray, centres: np.ndarray,
                         out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """A copy of ``out`` with frames ``idx`` estimated again at ``centres`` (m, 3), found only where the
        verifier vouches (``vouch_all``); ``out`` itself untouched, for the caller to adopt what it keeps."""
        scratch = {key: v.copy() for key, v in out.items()}
        scratch["found"][idx] = False
        self._estimate(frames, idx, centres, scratch, vouch_all=True)
        return scratch

    def _retry_at_last(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """Frames not found (but for still ones), estimated again at the centre of the last found frame before them, in
        one batch, and kept where the verifier vouches: a fish too slow to leave the background
        stays where it was while clutter (ripples, a moving shadow) makes the blobs."""
        if self.est.verifier is None:
            return
        miss = np.flatnonzero(~out["found"] & ~self.still)  # a still frame's guess was the last centre already
        found = np.flatnonzero(out["found"])
        before = np.searchsorted(found, miss) - 1  # the last found frame before each miss (-1: none in this chunk)
        starts = np.array([out["keypoints_raw"][found[b]].mean(0) if b >= 0 else self.center for b in before]).reshape(-1, 3)
        ok = np.isfinite(starts).all(1)
        if not ok.any():
            return
        idx = miss[ok]
        scratch = self._estimated_apart(frames, idx, starts[ok].astype(np.float64), out)
        _adopt(out, scratch, idx[self.verified[idx]])

    def _guesses(self, frames: np.ndarray) -> list[np.ndarray | None]:
        """Per frame a first centre (3,) mm from the foreground blob chosen by the previous frame's
        centre, else that centre when no blob is left (the object stopped), or None (no foreground
        to follow: left to :meth:`_redetect`)."""
        if self.bg is None or self.floor is None:  # left to _redetect
            return [None] * len(frames)
        masks = self.fg.masks(frames)
        last, out = self.center, []  # self.still: reset by track_chunk
        for i, (d, m) in enumerate(zip(frames, masks, strict=True)):
            labels, keep = self.fg.blobs(d, m)
            masks[i] = self.fg.clean(labels, keep)
            g, jumped = self.blob_guess(d, labels, keep, last)
            if g is None and np.isfinite(last).all():
                g, self.still[i] = last, True  # no blob at all: an object that stopped is in the background
            out.append(g)
            if g is not None and not jumped:
                last = g  # a blob far from the last centre may be clutter: keep looking where the object was
        self.masks = masks
        return out

    def unchanged(self, now: np.ndarray, before: np.ndarray, kps: np.ndarray) -> float:
        """How little the cube's window around keypoints (T, 3) changed from ``before`` to ``now``, in
        [0, 1]: 1 when fewer pixels than ``min_area`` of the cube changed by more than ``still_tol``
        (3 sigma of the image's typical noise; 3x3 median, as speckle is single pixels), 0 from twice
        that: an object that left shows what was behind it, over its whole area."""
        c = kps.mean(0).astype(np.float64)
        k, s = self.k, self.stride
        size = k.fx * self.cube / c[2]
        u, v = project(k, c)
        u0, v0 = max(int(u - size / 2), 0), max(int(v - size / 2), 0)
        u1, v1 = min(int(u + size / 2) + 1, k.width), min(int(v + size / 2) + 1, k.height)
        if u1 - u0 < 3 or v1 - v0 < 3:
            return 0.0
        a = now[v0:v1:s, u0:u1:s].astype(np.float32)
        b = before[v0:v1:s, u0:u1:s].astype(np.float32)
        changed = ((a > 0) != (b > 0)) | (np.abs(a - b) > self.still_tol)
        n = int(cv2.medianBlur(changed.view(np.uint8), 3).sum())
        limit = self.s.min_area * (size / s) ** 2
        return float(np.clip(2 - n / limit, 0, 1))

    def _resolve_still(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """In order, a still frame (its guess the last centre) is found when its estimate is confident
        (the floor band shows the body) or its window did not change since the last found frame (at
        most ``still_gap`` back)."""
        for i in np.flatnonzero(self.still):
            seen = np.flatnonzero(out["found"][max(i - self.s.still_gap, 0) : i])
            if len(seen):  # the last found frame a few frames back: a lone weak frame does not end a still track
                j = max(i - self.s.still_gap, 0) + seen[-1]
                before, kps = frames[j], out["keypoints_raw"][j]
            else:
                before, kps = (self.prev or (None, None)) if i < self.s.still_gap else (None, None)
            lost = before is None or not np.isfinite(kps).all()
            conf = max(out["confidence"][i], 0.0 if lost else self.unchanged(frames[i], before, kps))
            keep = conf >= self.s.min_confidence or self.verified[i]
            out["confidence"][i] = conf
            out["found"][i] = keep
            out["source"][i] = TRACKED if keep else NOT_FOUND

    def _estimate(self, frames: np.ndarray, idx: np.ndarray, guesses: np.ndarray, out: dict[str, np.ndarray],
                  vouch_all: bool = False) -> None:
        """Crop, network and re-centring passes for frames ``idx`` (m,) from centres (m, 3);
        ``vouch_all``: the verifier checks every estimate, not only those the foreground says little of."""
        centers, images, kps = self._passes(frames, idx, guesses)
        with self.timer("confidence"):
            conf = self.confidence(frames, idx, kps, centers)
        with self.timer("verify"):
            conf, verified = self.verify(frames, idx, centers, conf, vouch_all or self.chained)
        self.verified[idx] = verified
        good = verified | self.still[idx] | ((conf >= self.s.min_confidence) & (not self.chained))  # still: by _resolve_still
        out["confidence"][idx] = conf
        out["center"][idx] = centers
        out["keypoints_raw"][idx] = kps  # those of frames not found end as NaN (track_chunk)
        out["found"][idx[good]] = True
        out["source"][idx[good]] = TRACKED
        if self.twists:
            with self.timer("network"):
                out["twists"][idx] = self.para_twists(images)

    def _passes(self, frames: np.ndarray, idx: np.ndarray, guesses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(crop centres (m, 3), network inputs, keypoints (m, T, 3)) of frames ``idx`` from centres
        ``guesses``: the first crop as training's, then the re-centring passes by the run's rule
        (infer.recentring), a frame's pass its last once its crop moved less than the rule's ``settle``
        share of the cube from the one before (as :meth:`PoseEstimator.recentred`)."""
        rule, settle = self.est.recentring, self.est.recentring.settle * self.est.cube_mm
        with self.timer("crop"):
            centers = np.stack([self.refine(frames[i], c) for i, c in zip(idx, guesses, strict=True)])
            images = np.stack([self.crop(frames[i], c) for i, c in zip(idx, centers, strict=True)])
        with self.timer("network"):
            kps = self.network(images, centers)
        active = np.arange(len(idx))
        for _ in range(self.s.recentre):
            with self.timer("crop"):
                new = np.stack([rule.around(kps[a].mean(0), partial(self.refine, frames[idx[a]])) for a in active])
                settled = np.linalg.norm(new - centers[active], axis=1) < settle
                centers[active] = new
                images[active] = np.stack([self.crop(frames[idx[a]], c) for a, c in zip(active, new, strict=True)])
            with self.timer("network"):
                kps[active] = self.network(images[active], centers[active])
            active = active[~settled]
            if not len(active):
                break
        return centers, images, kps

    def verify(self, frames: np.ndarray, idx: np.ndarray, centers: np.ndarray, conf: np.ndarray,
               vouch_all: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(confidence, verified) of estimates at ``centers`` (m, 3) of frames ``idx``, where the
        estimator has a verifier (:mod:`infer.verify`) and its probability p that the cube holds the
        object: verified when p clears the verifier's threshold; the confidence is p where the
        foreground says little (a body too slow to leave the background, or ``vouch_all``), and
        p too where the foreground says much but p is under ``veto`` (a blob of clutter)."""
        verified = np.zeros(len(idx), bool)
        ver = self.est.verifier
        if ver is None or not len(idx):
            return conf, verified
        p = ver.probabilities_in([frames[i] for i in idx], self.k, centers.astype(np.float64))
        if vouch_all:
            return p, p >= ver.cfg.threshold
        weak = conf < self.s.min_confidence
        conf = np.where(weak, np.maximum(conf, p), np.where(p < self.s.veto, p, conf))
        return conf, p >= ver.cfg.threshold

    def _redetect(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """The estimator's own detection for frames with a weak estimate (or all, without a
        background; with a verifier, every frame not found); kept where it is confident and beats the
        tracked one. Top views with a verifier: where what moved holds no object, its detection of the
        frame alone (a mouse still from the start is in the background; there is no blob to follow);
        and after any find, the frames after it estimated at its centre (:meth:`_retry_at_last`)."""
        every = self.bg is None or self.floor is None  # front views: the estimator's detection on every frame
        ver = self.est.verifier
        weak = np.flatnonzero(~out["found"] & ((out["confidence"] > 0) | every | (ver is not None)))
        weak = weak if every else self._spaced(weak)
        if not len(weak):
            return
        # top views with a background: the geometric detector of what moved (fast), its estimate then checked
        # by the verifier when there is one (else by the foreground); else the estimator's own choice
        res = self.est.estimate_batch([frames[i] for i in weak], [self.k] * len(weak), background=self.bg, learned=every,
                                      para_first=False)
        alone = ([j for j, r in enumerate(res) if not (r.found and r.confidence >= ver.cfg.threshold)]
                 if ver is not None and not every else [])
        if alone:  # nothing that moved is the object (the verifier's word): its choice in the frame alone
            for j, r in zip(alone, self.est.estimate_batch([frames[weak[j]] for j in alone], [self.k] * len(alone),
                                                           para_first=False), strict=True):
                res[j] = r
        before = int(out["found"].sum())
        chosen = np.full(len(weak), every)
        chosen[alone] = True
        self._keep_detections(frames, out, weak, res, chosen)
        if ver is not None and not every and out["found"].sum() > before:  # the frames after a find, at its centre
            self._retry_at_last(frames, out)

    def _keep_detections(self, frames: np.ndarray, out: dict[str, np.ndarray], weak: np.ndarray, res: list,
                         chosen: np.ndarray) -> None:
        """Detections ``res`` of frames ``weak`` kept where confident and more confident than the tracked
        estimate: with a verifier, its choice (``chosen``: the estimator's own detection) or its probability
        at the geometric estimate."""
        ver = self.est.verifier
        for i, r, own in zip(weak, res, chosen, strict=True):
            if not r.found:
                continue
            seen = float(self.confidence(frames, np.array([i]), r.keypoints[None], r.center[None])[0])
            if ver is None:
                ok, conf = seen >= self.s.min_confidence, seen
            else:
                ok, conf = own or r.confidence >= ver.cfg.threshold, max(seen, r.confidence)
            if ok and conf > out["confidence"][i]:
                self._take(frames, out, i, r, conf)

    def _take(self, frames: np.ndarray, out: dict[str, np.ndarray], i: int, r, conf: float) -> None:
        """Frame ``i``'s estimate replaced by the estimator's ``r`` (found, a detection) at confidence ``conf``; with
        para's twists, those of the crop at ``r``'s centre (before, the replaced estimate's stayed)."""
        out["found"][i], out["source"][i], out["confidence"][i] = True, DETECTED, conf
        out["keypoints_raw"][i], out["center"][i] = r.keypoints, r.center
        if "twists" in out:
            with self.timer("network"):
                out["twists"][i] = self.para_twists(self.crop(frames[i], np.asarray(r.center, np.float64))[None])[0]

    def _bridge(self, out: dict[str, np.ndarray]) -> None:
        """A single weak frame (confidence >= ``keep_confidence``) between two found ones is found: a
        track continues on weaker evidence than it starts on (hysteresis)."""
        f, c = out["found"], out["confidence"]
        gap = np.flatnonzero(~f[1:-1] & f[:-2] & f[2:] & (c[1:-1] >= self.s.keep_confidence)) + 1
        for i in gap:
            if np.isfinite(out["keypoints_raw"][i]).all():
                f[i], out["source"][i] = True, TRACKED

    def _drop_short_runs(self, out: dict[str, np.ndarray]) -> None:
        """Found frames in a run shorter than ``min_run`` between not-found ones are not found (as a
        tracker's minimum hits): a body stays in view for more than a frame, speckle and flying pixels
        do not. A run touching the chunk's end is kept; one at its start counts the last chunk's frame."""
        f, n = out["found"], len(out["found"])
        prev = self.prev is not None and np.isfinite(self.prev[1]).all()  # the last chunk ended on a found frame
        i = 0
        while i < n:
            if not f[i]:
                i += 1
                continue
            j = i
            while j < n and f[j]:
                j += 1
            if j - i < self.s.min_run and j < n and not (i == 0 and prev):
                f[i:j] = False
                out["source"][i:j] = NOT_FOUND
            i = j

    def _spaced(self, weak: np.ndarray) -> np.ndarray:
        """Of a run of weak frames, every ``redetect_every``-th (detection costs ~10-100 ms a frame)."""
        weak_set, keep, last = set(weak.tolist()), [], 0
        for i in weak.tolist():
            if i - 1 not in weak_set or i - last >= self.s.redetect_every:  # a run's first, then every k-th
                keep.append(i)
                last = i
        return np.array(keep, int)


def passes_of(settings: TrackSettings, est: PoseEstimator) -> TrackSettings:
    """``settings`` with the re-centring passes as a number: the run's where they say None."""
    return settings if settings.recentre is not None else replace(settings, recentre=est.recentre)


def session_meta(rec: Recording, est: PoseEstimator, k: Intrinsics, settings: TrackSettings) -> SessionMeta:
    return SessionMeta(recording=str(rec.path), frames=len(rec), run=str(est.run), keypoint_names=list(est.skel.keypoints),
                       parents=[int(p) for p in est.skel.parents], intrinsics=k.as_array().tolist(), cube_mm=float(est.cube_mm),
                       chunk=settings.chunk, settings=asdict(settings))


def track(rec: Recording, est: PoseEstimator, k: Intrinsics, out: Path, name: str, settings: TrackSettings = TrackSettings(),
          resume: bool = False, smooth: bool = True, stop_after_chunks: int | None = None, progress: bool = True,
          fps: float = 30.0) -> dict:
    """Track ``rec`` into ``out/<name>.h5`` and ``.csv``; returns the stage timings and the paths
    (``h5`` None when stopped early by ``stop_after_chunks``, as a killed run would be)."""
    from tqdm import tqdm

    if (k.height, k.width) != tuple(rec.shape):
        raise ValueError(f"{rec.path}: frames are {rec.shape[1]}x{rec.shape[0]} but the intrinsics are for {k.width}x{k.height}")
    settings = passes_of(settings, est)
    writer = SessionWriter(out, name, session_meta(rec, est, k, settings), resume)
    start = writer.next_frame()
    times = rec.timestamps if rec.timestamps is not None else np.arange(len(rec)) / fps
    bg_file = writer.partial / "background.npy"  # (2, H, W): depth and noise
    t0 = time.perf_counter()
    if bg_file.is_file():
        background, noise = np.load(bg_file)
    elif settings.background:
        background, noise = build_background(rec, settings.background_frames, settings.background_quantile)
        np.save(bg_file.with_suffix(".tmp.npy"), np.stack([background, noise]))
        bg_file.with_suffix(".tmp.npy").replace(bg_file)
    else:
        background = noise = None
    tracker = Tracker(est, k, background, settings, noise)
    tracker.timer.seconds["background"] = time.perf_counter() - t0
    if start > 0:  # the tracker's state after the last whole chunk: its centre, last frame and keypoints
        last = writer.load_chunk(writer.done()[-1])
        tracker.center = last["state_center"]
        tracker.prev = (rec.read(start - 1, start)[0], last["keypoints_raw"][-1])
    bar = tqdm(total=len(rec), initial=start, unit="frame", desc=f"track {name}", disable=not progress, smoothing=0.1)
    threads = torch.get_num_threads()
    torch.set_num_threads(settings.threads)
    try:
        written = 0
        for s, frames in _prefetch(rec.chunks(start, settings.chunk), tracker.timer):
            res = tracker.track_chunk(frames)
            res.update(frame=np.arange(s, s + len(frames), dtype=np.int64), timestamp=np.asarray(times[s : s + len(frames)], np.float64),
                       state_center=tracker.center)
            with tracker.timer("write"):
                writer.write_chunk(s, res)
            bar.update(len(frames))
            written += 1
            if stop_after_chunks is not None and written >= stop_after_chunks:
                return {"h5": None, "csv": None, "seconds": dict(tracker.timer.seconds), "frames": written * settings.chunk}
    finally:
        bar.close()
        torch.set_num_threads(threads)
    with tracker.timer("write"):
        h5, csv = writer.finish(smooth)
    return {"h5": h5, "csv": csv, "seconds": dict(tracker.timer.seconds), "frames": len(rec) - start}


def _prefetch(chunks: Iterator, timer: Timer) -> Iterator:
    """The next chunk is decoded in a thread while this one is tracked (PyAV and file reads release
    the GIL); ``decode`` times only the wait for it."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:
        nxt = pool.submit(next, chunks, None)
        while True:
            with timer("decode"):
                item = nxt.result()
            if item is None:
                return
            nxt = pool.submit(next, chunks, None)
            yield item


def resolve_intrinsics(rec: Recording, camera: str | None = None, intrinsics: str | None = None) -> Intrinsics:
    """``--intrinsics fx,fy,cx,cy`` over ``--camera NAME`` over the recording's own; a clear error
    when none is given or the camera's resolution is not the frames'."""
    from synth.cameras import choose_intrinsics

    return choose_intrinsics(rec.shape, str(rec.path), camera, intrinsics, rec.intrinsics, "the recording's")


def session_name(recording: Path) -> str:
    """The session files' name of a recording: a file's stem, a folder's name."""
    return recording.stem if recording.is_file() else recording.name


def track_files(recording: Path, run: Path, out: Path, camera: str | None = None, intrinsics: str | None = None,
                size: str | None = None, smooth: bool = True, resume: bool = False, video_frames: int | None = 1800,
                settings: TrackSettings = TrackSettings(), progress: bool = True, est: PoseEstimator | None = None,
                nwb: bool = False) -> dict:
    """``infer track``: the session's HDF5 and CSV, then its overlay MP4 and summary PNG (and with
    ``nwb`` its NWB file), in ``out``; ``est``: the run's estimator already loaded (a study's worker
    keeps its traced graphs)."""
    from infer.overlay_video import write_overlay, write_summary
    from infer.readers import open_recording

    rec = open_recording(recording, size)
    k = resolve_intrinsics(rec, camera, intrinsics)
    est = est or PoseEstimator.load(run)
    name = session_name(recording)
    res = track(rec, est, k, out, name, settings, resume, smooth, progress=progress)
    t = time.perf_counter()
    if video_frames != 0:
        res["mp4"] = write_overlay(rec, res["h5"], out / f"{name}.mp4", video_frames)
    res["png"] = write_summary(res["h5"], out / f"{name}_summary.png")
    res["seconds"]["video"] = time.perf_counter() - t
    rec.close()
    if nwb:
        from infer.nwb import write_nwb

        res["nwb"] = write_nwb(res["h5"])
    return res
