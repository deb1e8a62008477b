"""Pose through a whole recording: chunks of frames, a background model, batched crops and network.

Per chunk of N frames (all steps batched or vectorised over the chunk):

1. foreground: pixels nearer than the recording's background (per-pixel median of sampled frames)
   by ``fg_mm``, on every ``stride``-th pixel; its blobs per frame;
2. association: frame t takes the blob nearest frame t-1's estimate (within ``max_jump`` cubes),
   else the largest; no blob: not found (the object left), or the estimator's own detection when
   there is no background;
3. crop at the blob's refined centre of mass (training's centring: floor-band or depth-gated points
   in the cube), with the floor plane fitted once per image cell on the background (a static camera);
4. one network pass for the chunk, then ``recentre`` passes cropping around each estimate's
   keypoint centroid (as :meth:`PoseEstimator.estimate_batch`);
5. confidence: the fraction of keypoints that project onto foreground at their own depth; frames
   below ``min_confidence`` are estimated again by the estimator's per-frame detection, and stay
   not found unless that is confident.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from infer.detect import build_background as detect_background
from infer.estimator import PoseEstimator
from infer.readers import Recording
from infer.session import SessionMeta, SessionWriter
from synth.camera import Intrinsics, project
from train.data import floor_of
from train.preprocess import crop_normalized, floor_plane

NOT_FOUND, TRACKED, DETECTED = 0, 1, 2


@dataclass(frozen=True)
class TrackSettings:
    """How the tracker finds and follows the object (saved with the session)."""

    chunk: int = 128  # frames per batch and per atomically written chunk
    fg_mm: float = 10.0  # foreground: this much nearer than the background
    stride: int = 4  # foreground mask on every stride-th pixel
    min_area: float = 0.02  # smallest blob, fraction of the cube's image area
    max_jump: float = 0.5  # cubes: a blob farther than this from frame t-1's estimate is another object
    min_confidence: float = 0.5
    redetect_every: int = 4  # frames: in a run of weak estimates, the estimator's detection on every this-th
    conf_tol: float = 0.25  # cubes: a keypoint is on the object when foreground lies this near its depth
    background_frames: int = 32
    refine_stride: int = 2  # every this-th pixel of the cube's window makes the centre of mass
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


def build_background(rec: Recording, n: int = 32) -> np.ndarray:
    """Per-pixel median (H, W) float32 mm of ``n`` frames spread over the recording
    (:func:`infer.detect.build_background`): the scene without the moving object, provided it moves."""
    idx = np.unique(np.linspace(0, len(rec) - 1, min(n, len(rec))).round().astype(int))
    return np.asarray(detect_background(np.stack([rec.read(i, i + 1)[0] for i in idx])), np.float32)


def back_project(k: Intrinsics, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Pixels (u, v) at depth z mm -> camera-frame points (..., 3) mm."""
    return np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], -1)


class Tracker:
    """Tracks one object through chunks; ``center`` (3,) mm is the last estimate's (NaN: lost)."""

    def __init__(self, est: PoseEstimator, k: Intrinsics, background: np.ndarray | None, settings: TrackSettings = TrackSettings()):
        self.est, self.k, self.bg, self.s = est, k, background, settings
        self.cube, self.floor = est.cube_mm, floor_of(est.cfg)
        self.gate = est.cfg.gate_mm if est.cfg.gate_mm > 0 else self.cube / 2
        self.center = np.full(3, np.nan)
        self.planes: dict[tuple[int, int], tuple[np.ndarray, float] | None] = {}
        self.timer = Timer()
        z = float(np.median(background[background > 0])) if background is not None and (background > 0).any() else 1000.0
        side = k.fx * self.cube / z  # the cube's image size at the background's depth (px)
        self.min_area_ds = settings.min_area * side**2 / settings.stride**2
        self.max_jump_px = settings.max_jump * side
        self.bg_ds = None if background is None else background[:: settings.stride, :: settings.stride]
        self.twists = settings.twists and type(est.model).__name__ == "Para"

    # -- detection and association -------------------------------------------------------------
    def foreground(self, frames: np.ndarray) -> np.ndarray:
        """(n, h, w) bool on the strided grid: depth nearer than the background by ``fg_mm``."""
        s = self.s.stride
        d = frames[:, ::s, ::s].astype(np.float32)
        return (d > 0) & ((self.bg_ds == 0) | (self.bg_ds - d > self.s.fg_mm))  # bg 0: never any depth there

    def blob_guess(self, depth: np.ndarray, mask: np.ndarray, last: np.ndarray) -> np.ndarray | None:
        """Centre of mass (3,) mm of the chosen blob of ``mask`` (h, w), or None."""
        s = self.s.stride
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
        ok = [j for j in range(1, n) if stats[j, cv2.CC_STAT_AREA] >= self.min_area_ds]
        if not ok:
            return None
        j = max(ok, key=lambda j: stats[j, cv2.CC_STAT_AREA])
        if np.isfinite(last).all():
            uv = project(self.k, last) / s
            dist = {i: float(np.hypot(*(cents[i] - uv))) for i in ok}
            near = min(ok, key=dist.get)
            if dist[near] * s <= self.max_jump_px:
                j = near
        v, u = np.nonzero(labels == j)
        z = depth[v * s, u * s].astype(np.float64)
        return back_project(self.k, u * s, v * s, z).mean(0)

    # -- centring and crops --------------------------------------------------------------------
    def plane(self, depth: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The floor plane near ``c``: fitted once per 32-px image cell on the background."""
        if self.floor is None:
            return None
        if self.bg is None:
            return floor_plane(depth, self.k, c, self.cube)
        u, v = project(self.k, c)
        key = (int(u // 32), int(v // 32))
        if key not in self.planes:
            self.planes[key] = floor_plane(self.bg, self.k, c, self.cube)
        return self.planes[key] if self.planes[key] is not None else floor_plane(depth, self.k, c, self.cube)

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
            vv, uu = np.nonzero((win > 0) & (np.abs(win.astype(np.float32) - np.float32(c[2])) < half))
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
        """The batch padded to a multiple of the chunk size: one traced graph (and one set of
        oneDNN kernels) serves every chunk."""
        pad = -len(images) % self.s.chunk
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
    def confidence(self, frames: np.ndarray, kps: np.ndarray) -> np.ndarray:
        """(n,) fraction of each estimate's keypoints (n, T, 3) whose 5x5 pixel neighbourhood holds a
        foreground pixel within ``conf_tol`` cubes of the keypoint's depth."""
        n, h, w = frames.shape
        uv = np.round(project(self.k, kps.astype(np.float64))).astype(int)  # (n, T, 2)
        off = np.arange(-2, 3)
        uu = np.clip(uv[..., 0, None, None] + off[None, :], 0, w - 1)  # (n, T, 1, 5)
        vv = np.clip(uv[..., 1, None, None] + off[:, None], 0, h - 1)  # (n, T, 5, 1)
        d = frames[np.arange(n)[:, None, None, None], vv, uu].astype(np.float32)  # (n, T, 5, 5)
        ok = (d > 0) & (np.abs(d - kps[..., 2, None, None]) < self.s.conf_tol * self.cube)
        if self.bg is not None:
            b = self.bg[vv, uu]
            ok &= (b == 0) | (b - d > self.s.fg_mm)
        inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
        return (ok.any((-1, -2)) & inside).mean(-1)

    # -- one chunk -----------------------------------------------------------------------------
    def track_chunk(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """Frames (n, H, W) uint16 -> per-frame found, source, confidence, center (n, 3), keypoints (n, T, 3)."""
        n, t = len(frames), len(self.est.skel.keypoints)
        out = {"found": np.zeros(n, bool), "source": np.zeros(n, np.int8), "confidence": np.zeros(n, np.float32),
               "center": np.full((n, 3), np.nan, np.float32), "keypoints_raw": np.full((n, t, 3), np.nan, np.float32)}
        if self.twists:
            out["twists"] = np.full((n, t, 6), np.nan, np.float32)
        with self.timer("detect"):
            guesses = self._guesses(frames)
        idx = np.array([i for i, g in enumerate(guesses) if g is not None], int)
        if len(idx):
            self._estimate(frames, idx, np.stack([guesses[i] for i in idx]), out)
        with self.timer("detect"):
            self._redetect(frames, out)
        found = np.flatnonzero(out["found"])
        self.center = out["keypoints_raw"][found[-1]].mean(0).astype(np.float64) if len(found) and found[-1] == n - 1 else np.full(3, np.nan)
        return out

    def _guesses(self, frames: np.ndarray) -> list[np.ndarray | None]:
        """Per frame a first centre (3,) mm from the foreground blob chosen by the previous frame's
        centre, or None (no background: left to :meth:`_redetect`)."""
        if self.bg is None:
            return [None] * len(frames)
        masks = self.foreground(frames)
        last, out = self.center, []
        for d, m in zip(frames, masks, strict=True):
            g = self.blob_guess(d, m, last)
            out.append(g)
            last = g if g is not None else last
        return out

    def _estimate(self, frames: np.ndarray, idx: np.ndarray, guesses: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """Crop, network and re-centring passes for frames ``idx`` (m,) from centres (m, 3)."""
        centers = guesses
        for p in range(1 + self.est.recentre):
            with self.timer("crop"):
                centers = np.stack([self.refine(frames[i], c) for i, c in zip(idx, centers, strict=True)])
                images = np.stack([self.crop(frames[i], c) for i, c in zip(idx, centers, strict=True)])
            with self.timer("network"):
                kps = self.network(images, centers)
            if p < self.est.recentre:
                centers = kps.mean(1)
        with self.timer("confidence"):
            conf = self.confidence(frames[idx], kps)
        good = conf >= self.s.min_confidence
        out["confidence"][idx] = conf
        out["center"][idx] = centers
        out["keypoints_raw"][idx[good]] = kps[good]
        out["found"][idx[good]] = True
        out["source"][idx[good]] = TRACKED
        if self.twists and good.any():
            with self.timer("network"):
                out["twists"][idx[good]] = self.para_twists(images)[good]

    def _redetect(self, frames: np.ndarray, out: dict[str, np.ndarray]) -> None:
        """The estimator's own detection for frames with a weak estimate (or all, without a
        background); kept where it is confident and beats the tracked one."""
        weak = np.flatnonzero(~out["found"] & ((out["confidence"] > 0) | (self.bg is None)))
        weak = self._spaced(weak)
        if not len(weak):
            return
        res = self.est.estimate_batch([frames[i] for i in weak], [self.k] * len(weak), background=self.bg)
        for i, r in zip(weak, res, strict=True):
            if not r.found:
                continue
            conf = float(self.confidence(frames[i : i + 1], r.keypoints[None])[0])
            if conf >= self.s.min_confidence and conf > out["confidence"][i]:
                out["found"][i], out["source"][i], out["confidence"][i] = True, DETECTED, conf
                out["keypoints_raw"][i], out["center"][i] = r.keypoints, r.center


    def _spaced(self, weak: np.ndarray) -> np.ndarray:
        """Of a run of weak frames, every ``redetect_every``-th (detection costs ~10-100 ms a frame)."""
        weak_set, keep, last = set(weak.tolist()), [], 0
        for i in weak.tolist():
            if i - 1 not in weak_set or i - last >= self.s.redetect_every:  # a run's first, then every k-th
                keep.append(i)
                last = i
        return np.array(keep, int)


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
    writer = SessionWriter(out, name, session_meta(rec, est, k, settings), resume)
    start = writer.next_frame()
    times = rec.timestamps if rec.timestamps is not None else np.arange(len(rec)) / fps
    bg_file = writer.partial / "background.npy"
    t0 = time.perf_counter()
    if bg_file.is_file():
        background = np.load(bg_file)
    else:
        background = build_background(rec, settings.background_frames) if settings.background else np.zeros(0, np.float32)
        np.save(bg_file.with_suffix(".tmp.npy"), background)
        bg_file.with_suffix(".tmp.npy").replace(bg_file)
    tracker = Tracker(est, k, background if background.size else None, settings)
    tracker.timer.seconds["background"] = time.perf_counter() - t0
    if start > 0:
        tracker.center = writer.load_chunk(writer.done()[-1])["state_center"]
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
    h, w = rec.shape
    if intrinsics:
        try:
            fx, fy, cx, cy = (float(v) for v in intrinsics.split(","))
        except ValueError:
            raise ValueError(f"--intrinsics {intrinsics!r}: expected four numbers fx,fy,cx,cy in pixels") from None
        k = Intrinsics(fx, fy, cx, cy, w, h)
    elif camera:
        from synth.cameras import camera as camera_model

        k = camera_model(camera).intrinsics
        if (k.width, k.height) != (w, h):
            raise ValueError(f"--camera {camera} is {k.width}x{k.height} but {rec.path} has {w}x{h} frames; "
                             "pick the preset of that resolution or pass --intrinsics fx,fy,cx,cy")
    elif rec.intrinsics is not None:
        k = rec.intrinsics
    else:
        from synth.cameras import CAMERAS

        raise ValueError(f"{rec.path}: no intrinsics in the recording; pass --camera NAME ({', '.join(sorted(CAMERAS))}) "
                         "or --intrinsics fx,fy,cx,cy")
    k.check(f"intrinsics for {rec.path}")
    return k


def track_files(recording: Path, run: Path, out: Path, camera: str | None = None, intrinsics: str | None = None,
                size: str | None = None, smooth: bool = True, resume: bool = False, video_frames: int | None = 1800,
                settings: TrackSettings = TrackSettings(), progress: bool = True) -> dict:
    """``infer track``: the session's HDF5 and CSV, then its overlay MP4 and summary PNG, in ``out``."""
    from infer.overlay_video import write_overlay, write_summary
    from infer.readers import open_recording

    rec = open_recording(recording, size)
    k = resolve_intrinsics(rec, camera, intrinsics)
    est = PoseEstimator.load(run)
    name = recording.stem if recording.is_file() else recording.name
    res = track(rec, est, k, out, name, settings, resume, smooth, progress=progress)
    t = time.perf_counter()
    if video_frames != 0:
        res["mp4"] = write_overlay(rec, res["h5"], out / f"{name}.mp4", video_frames)
    res["png"] = write_summary(res["h5"], out / f"{name}_summary.png")
    res["seconds"]["video"] = time.perf_counter() - t
    rec.close()
    return res
