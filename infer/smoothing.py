"""Smoothing of keypoint tracks (N, ...) with NaN where the object was not found, and their jitter.

- :func:`one_euro`: causal, for live use (Casiez, Roussel and Vogel, CHI 2012): a first-order
  low-pass whose cutoff rises with speed, so slow motion is smoothed and fast motion does not lag.
- :func:`savgol`: offline Savitzky-Golay (scipy) on each run of found frames separately, so a gap
  never bleeds into its neighbours.
- :func:`jitter`: mean norm of the acceleration (second difference), or of its error against a
  ground truth: the figure that smoothing should lower without raising the keypoint error.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

ONE_EURO = {"min_cutoff": 1.0, "beta": 0.02, "d_cutoff": 1.0}  # Hz, 1 / mm, Hz
SAVGOL = {"window": 9, "order": 2}  # frames


def _alpha(dt: np.ndarray | float, cutoff: np.ndarray | float) -> np.ndarray:
    """Smoothing factor of a first-order low-pass of ``cutoff`` Hz sampled every ``dt`` s."""
    tau = 1.0 / (2 * np.pi * np.asarray(cutoff))
    return 1.0 / (1.0 + tau / dt)


def segments(found: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in ``found`` (N,)."""
    edges = np.flatnonzero(np.diff(np.r_[0, found.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _found(track: np.ndarray) -> np.ndarray:
    return np.isfinite(track.reshape(len(track), -1)).all(1)


def one_euro(track: np.ndarray, timestamps: np.ndarray | None = None, fps: float = 30.0, min_cutoff: float = ONE_EURO["min_cutoff"],
             beta: float = ONE_EURO["beta"], d_cutoff: float = ONE_EURO["d_cutoff"]) -> np.ndarray:
    """One-Euro filter of ``track`` (N, ...) along time, every scalar on its own; each run of found
    frames starts afresh (the first frame passes through). Speed ``dx`` from consecutive raw values
    (the reference implementation's), low-passed at ``d_cutoff``; cutoff ``min_cutoff + beta |dx|``.
    ``timestamps`` (N,) s, else ``1 / fps`` between frames."""
    x = np.asarray(track, np.float64)
    t = np.arange(len(x)) / fps if timestamps is None else np.asarray(timestamps, np.float64)
    out = np.full_like(x, np.nan)
    for s, e in segments(_found(x)):
        prev_raw, prev_hat, dx_hat = x[s], x[s].copy(), np.zeros_like(x[s])
        out[s] = prev_hat
        for i in range(s + 1, e):
            dt = max(t[i] - t[i - 1], 1e-6)
            dx_hat = dx_hat + _alpha(dt, d_cutoff) * ((x[i] - prev_raw) / dt - dx_hat)
            a = _alpha(dt, min_cutoff + beta * np.abs(dx_hat))
            prev_hat = prev_hat + a * (x[i] - prev_hat)
            prev_raw = x[i]
            out[i] = prev_hat
    return out.astype(np.asarray(track).dtype if np.issubdtype(np.asarray(track).dtype, np.floating) else np.float64)


def savgol(track: np.ndarray, window: int = SAVGOL["window"], order: int = SAVGOL["order"]) -> np.ndarray:
    """Savitzky-Golay along time on each run of found frames; a run shorter than ``window`` uses
    the longest odd window that fits (kept raw when that is not above ``order``)."""
    x = np.asarray(track, np.float64)
    out = np.full_like(x, np.nan)
    for s, e in segments(_found(x)):
        w = min(window, e - s if (e - s) % 2 else e - s - 1)
        out[s:e] = savgol_filter(x[s:e], w, order, axis=0) if w > order else x[s:e]
    return out.astype(np.asarray(track).dtype if np.issubdtype(np.asarray(track).dtype, np.floating) else np.float64)


def acceleration(track: np.ndarray) -> np.ndarray:
    """Second difference (N - 2, T, 3) of a track (N, T, 3): mm per frame^2; NaN where a frame is missing."""
    x = np.asarray(track, np.float64)
    return x[2:] - 2 * x[1:-1] + x[:-2]


def jitter(track: np.ndarray, truth: np.ndarray | None = None) -> float:
    """Mean over frames and keypoints of |acceleration| (mm / frame^2) of ``track`` (N, T, 3), or of
    its error against ``truth`` (N, T, 3) when given; only triples of consecutive found frames count."""
    a = acceleration(track)
    if truth is not None:
        a = a - acceleration(truth)
    norm = np.linalg.norm(a, axis=-1)
    norm = norm[np.isfinite(norm)]
    return float(norm.mean()) if norm.size else float("nan")
