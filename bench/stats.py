"""Figures over seeds and test frames: means across seeds, paired bootstrap intervals over frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import bootstrap


@dataclass(frozen=True)
class Ratio:
    """mean(a) / mean(b) over the same test frames, with its paired bootstrap 95% interval."""

    value: float
    low: float
    high: float
    seeds: int

    def __str__(self) -> str:
        return f"{self.value:.3f} [{self.low:.3f}, {self.high:.3f}]"


def seed_mean(errors: list[np.ndarray]) -> np.ndarray:
    """Per-frame error (N,) averaged over seeds, each (N,) on the same test frames."""
    shapes = {e.shape for e in errors}
    if len(shapes) != 1:
        raise ValueError(f"seed_mean: the seeds' error arrays differ in shape {sorted(shapes)}; expected the same test frames")
    return np.mean(np.stack(errors), 0)


def paired_ratio(a: list[np.ndarray], b: list[np.ndarray], resamples: int = 2000, seed: int = 0) -> Ratio:
    """Ratio of mean errors of method a to method b (per-frame errors of each seed): the seeds' per-frame
    mean, then frames resampled with their pairs kept (both methods saw the same frame)."""
    ea, eb = seed_mean(a), seed_mean(b)
    value = float(ea.mean() / eb.mean())
    res = bootstrap((ea, eb), lambda x, y, axis=-1: x.mean(axis) / y.mean(axis), paired=True, vectorized=True,
                    n_resamples=resamples, confidence_level=0.95, method="percentile", rng=np.random.default_rng(seed))
    lo, hi = res.confidence_interval
    return Ratio(value, float(lo), float(hi), min(len(a), len(b)))
