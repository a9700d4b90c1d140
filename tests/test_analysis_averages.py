"""Time means of step-sampled signals and their block-average standard errors (:mod:`fluidbed.analysis.averages`)."""

import math

import numpy as np
import pytest

from fluidbed.analysis.averages import block_standard_error, ratio_stderr, startup_sensitivity, time_mean, time_weights


def test_time_weights_are_the_step_lengths():
    assert time_weights([0.1, 0.2, 0.4]).tolist() == pytest.approx([0.1, 0.1, 0.2])
    assert time_weights([0.3]).tolist() == [1.0]


def test_time_mean_weights_by_step_and_window():
    t = np.array([0.1, 0.2, 0.4, 0.5])  # steps 0.1, 0.1, 0.2, 0.1
    y = np.array([1.0, 2.0, 4.0, 8.0])
    assert time_mean(t, y) == pytest.approx((0.1 * 1 + 0.1 * 2 + 0.2 * 4 + 0.1 * 8) / 0.5)
    assert time_mean(t, y, 0.2) == pytest.approx((0.2 * 4 + 0.1 * 8) / 0.3)
    with pytest.raises(ValueError):
        time_mean(t, y, 0.6)


def test_block_standard_error_of_white_noise_matches_sigma_over_sqrt_n():
    rng = np.random.default_rng(1)
    t = np.arange(1, 40001) * 1e-4  # 4 s, uniform steps
    y = 100.0 + rng.normal(0.0, 5.0, t.size)
    out = block_standard_error(t, y, 0.0, 4.0)
    assert out["mean"] == pytest.approx(100.0, abs=0.2)
    expected = 5.0 / math.sqrt(t.size)
    assert out["stderr"] == pytest.approx(expected, rel=0.6)
    assert out["n_blocks"] >= 5


def test_block_standard_error_sees_slow_oscillation():
    t = np.arange(1, 20001) * 1e-4  # 2 s
    y = np.sin(2 * np.pi * 3.3 * t)  # correlated: the error is not sigma / sqrt(samples)
    out = block_standard_error(t, y, 0.0, 2.0)
    assert out["stderr"] > 10 * (np.std(y) / math.sqrt(t.size))
    short = block_standard_error(t, y, 0.0, 0.05)
    assert short["n_blocks"] == 0 and math.isnan(short["stderr"])


def test_block_standard_error_of_a_long_oscillating_mean_is_its_noise_not_the_oscillation():
    """A slug-like oscillation (3.3 Hz, amplitude 1) plus white noise over 60 s: the error of the mean is that of
    the noise, sigma / sqrt(samples); the oscillation adds at most A / (pi f T) ~ 0.0016. Blocks shorter than the
    period would put it at ~0.02 (their means swing with the oscillation); 1-3 s blocks still carry an
    oscillation residue of ~A / (pi f L) each, so the estimate stays conservative, but within 2.5 x."""
    rng = np.random.default_rng(3)
    t = np.arange(1, 60001) * 1e-3
    y = np.sin(2 * np.pi * 3.3 * t) + rng.normal(0.0, 1.0, t.size)
    out = block_standard_error(t, y, 0.0, 60.0)
    expected = 1.0 / math.sqrt(t.size)
    assert expected < out["stderr"] < 2.5 * expected
    assert out["block_length"] >= 1.28 and out["n_blocks"] >= 10
    assert out["by_length"][0.16] > 2.5 * out["stderr"]


def test_startup_sensitivity_leaves_out_startups_past_the_end():
    t = np.arange(1, 1001) * 1e-3
    rows = startup_sensitivity(t, np.ones_like(t), (0.1, 0.5, 2.0), 1.0)
    assert [r["startup"] for r in rows] == [0.1, 0.5]
    assert all(r["mean"] == pytest.approx(1.0) for r in rows)


def test_ratio_stderr_adds_relative_errors_in_quadrature():
    assert ratio_stderr(102.0, 1.0, 100.0, 1.0) == pytest.approx(1.02 * math.hypot(1 / 102, 1 / 100))
    assert ratio_stderr(50.0, 0.0, 100.0, 0.0) == 0.0
