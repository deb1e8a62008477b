"""One-Euro, Savitzky-Golay and jitter against closed forms and scipy."""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from infer.smoothing import jitter, one_euro, savgol, segments


def test_one_euro_keeps_a_constant() -> None:
    x = np.full((50, 5, 3), 123.4)
    np.testing.assert_allclose(one_euro(x, fps=30.0), x, rtol=0, atol=1e-9)


def test_one_euro_lags_a_ramp_by_speed_times_tau() -> None:
    """A first-order low-pass at cutoff fc lags a ramp of speed v by v / (2 pi fc) once settled
    (exactly, in discrete time too); One-Euro's cutoff is min_cutoff + beta |v| there."""
    fps, v = 100.0, 50.0  # mm/s
    t = np.arange(3000) / fps
    x = (v * t)[:, None]
    for beta in (0.0, 0.02):
        y = one_euro(x, t, min_cutoff=1.0, beta=beta, d_cutoff=1.0)
        lag = v / (2 * np.pi * (1.0 + beta * v))
        np.testing.assert_allclose(x[-1] - y[-1], lag, rtol=1e-6)


def test_one_euro_restarts_after_a_gap() -> None:
    x = np.r_[np.zeros(10), np.full(3, np.nan), np.full(10, 100.0)][:, None]
    y = one_euro(x, fps=30.0)
    assert np.isnan(y[10:13]).all() and y[13, 0] == 100.0 and (y[14:] == 100.0).all()


def test_savgol_is_scipys_on_each_segment() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 4, 3))
    np.testing.assert_allclose(savgol(x, 9, 2), savgol_filter(x, 9, 2, axis=0), atol=1e-12)
    gapped = x.copy()
    gapped[20:25] = np.nan
    gapped[40, 1, 2] = np.nan  # one coordinate lost: the whole frame is a gap
    y = savgol(gapped, 9, 2)
    assert segments(np.isfinite(y).all((1, 2))) == [(0, 20), (25, 40), (41, 60)]
    np.testing.assert_allclose(y[:20], savgol_filter(x[:20], 9, 2, axis=0), atol=1e-12)
    np.testing.assert_allclose(y[25:40], savgol_filter(x[25:40], 9, 2, axis=0), atol=1e-12)
    short = savgol(np.r_[x[:4], np.full((1, 4, 3), np.nan), x[5:8]], 9, 2)  # runs of 4 and 3 frames
    np.testing.assert_allclose(short[:4], savgol_filter(x[:4], 3, 2, axis=0), atol=1e-12)


def test_savgol_keeps_a_quadratic() -> None:
    t = np.arange(40.0)
    x = np.stack([0.3 * t**2 - t + 5, -0.1 * t**2, 2 * t], -1)[:, None]
    np.testing.assert_allclose(savgol(x, 9, 2), x, atol=1e-9)


def test_jitter_of_a_polynomial_with_noise() -> None:
    """Second difference of a quadratic: 2a; of iid noise sigma per coordinate: N(0, 6 sigma^2), so
    its 3-D norm has mean sqrt(6) sigma E|chi_3| = sqrt(6) sigma 2 sqrt(2 / pi)."""
    rng = np.random.default_rng(1)
    t = np.arange(20000.0)
    truth = np.stack([2e-6 * t**2, 1e-6 * t**2, 0 * t], -1)[:, None]  # (N, 1, 3); up to 2 mm/s at 30 fps
    assert abs(jitter(truth) - 2 * np.hypot(2e-6, 1e-6)) < 1e-9
    sigma = 1.5
    noisy = truth + rng.normal(0, sigma, truth.shape)
    expected = np.sqrt(6) * sigma * 2 * np.sqrt(2 / np.pi)
    assert abs(jitter(noisy, truth) / expected - 1) < 0.02
    smoothed = savgol(noisy, 9, 2)
    assert jitter(smoothed, truth) < 0.2 * jitter(noisy, truth)  # smoothing: jitter well below half
    assert jitter(one_euro(noisy, fps=30.0), truth) < 0.5 * jitter(noisy, truth)


def test_jitter_skips_missing_frames() -> None:
    x = np.arange(10.0)[:, None, None] * np.ones((1, 2, 3))
    x[5] = np.nan
    assert jitter(x) == 0.0  # a ramp has no acceleration; triples touching frame 5 do not count
    assert np.isnan(jitter(np.full((5, 1, 3), np.nan)))
