"""Time means of sampled signals and their standard errors from block averages.

A signal y(t) is sampled at the ends of steps of varying length (a gas step, a DEM step): each
sample stands for the step that ends at it, so means are weighted by the step lengths
(:func:`time_weights`). The standard error of a time mean of a correlated signal is estimated by
cutting the window into blocks longer than the correlation time (:func:`block_standard_error`;
Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989), for the method). Times in s; y in its own unit
(the mean and its error come back in it).

Used by the similarity study (``fluidbed validate similarity``) for the fluidized pressure drop, and
by anyone averaging a run's ``/bed`` series.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = [
    "BLOCK_LENGTHS",
    "MIN_BLOCKS",
    "LONGEST_BLOCKS",
    "time_weights",
    "time_mean",
    "block_standard_error",
    "startup_sensitivity",
    "ratio_stderr",
]

BLOCK_LENGTHS = (0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.28, 2.56, 5.12)
"""Block lengths tried for the standard error of a time mean [s] (:func:`block_standard_error`)."""

MIN_BLOCKS = 10
"""A block length is used for the standard error only if the window holds at least this many blocks."""

LONGEST_BLOCKS = 3
"""The standard error is the largest over this many of the longest usable block lengths."""


def time_weights(t: Sequence[float]) -> np.ndarray:
    """Time weights [s] of samples taken at the ends of steps at times ``t`` [s]: the step lengths
    (the first sample gets the next one's; a single sample gets 1)."""
    t = np.asarray(t, dtype=float)
    if t.size == 1:
        return np.ones(1)
    w = np.diff(t)
    return np.concatenate([[w[0]], w])


def time_mean(t: Sequence[float], y: Sequence[float], t_start: float = -math.inf, t_stop: float = math.inf) -> float:
    """Time-weighted mean of samples y(t) with t_start < t <= t_stop [s] (each sample weighted by its step)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    w = time_weights(t)
    keep = (t > t_start) & (t <= t_stop)
    if not keep.any():
        raise ValueError(f"time_mean: no samples in ({t_start}, {t_stop}]")
    return float(np.sum(w[keep] * y[keep]) / np.sum(w[keep]))


def block_standard_error(t: Sequence[float], y: Sequence[float], t_start: float, t_stop: float,
                         block_lengths: Sequence[float] = BLOCK_LENGTHS, min_blocks: int = MIN_BLOCKS,
                         longest: int = LONGEST_BLOCKS) -> dict:
    """Standard error of the time mean of y over (t_start, t_stop] [s] from block averages.

    For each block length L [s] with at least ``min_blocks`` whole blocks in the window, the window
    is cut into n = floor(window / L) equal blocks and SE_L = std(block means, ddof=1) / sqrt(n).
    (lengths that leave a block without a sample are skipped; ``t`` ascending). SE_L is right once
    the blocks are longer than the correlation time. Blocks shorter than that
    mislead either way: positively correlated blocks make SE_L too small, and in an oscillating
    signal (a slugging bed) blocks shorter than the period make it too large, because the mean of
    an oscillation over a long window falls like 1/window, not 1/sqrt(window). So the error returned
    is the largest SE_L over the ``longest`` longest block lengths that keep ``min_blocks`` blocks
    (the largest of several, as one SE_L from 10-20 blocks is itself uncertain by ~20 %).
    Returns {"mean", "stderr", "block_length", "n_blocks", "by_length": {L: SE_L}} (mean and errors
    in y's unit, lengths in s).
    """
    window = t_stop - t_start
    mean = time_mean(t, y, t_start, t_stop)
    t = np.asarray(t, dtype=float)
    by_length = {}
    for L in block_lengths:
        n = int(math.floor(window / L + 1e-9))
        if n < min_blocks:
            continue
        edges = t_start + window / n * np.arange(n + 1)
        if np.any(np.diff(np.searchsorted(t, edges, side="right")) == 0):
            continue  # blocks shorter than the sampling: some hold no sample
        means = [time_mean(t, y, edges[k], edges[k + 1]) for k in range(n)]
        by_length[float(L)] = (float(np.std(means, ddof=1) / math.sqrt(n)), n)
    if not by_length:
        return {"mean": mean, "stderr": float("nan"), "block_length": None, "n_blocks": 0, "by_length": {}}
    L = max(sorted(by_length)[-longest:], key=lambda k: by_length[k][0])
    return {"mean": mean, "stderr": by_length[L][0], "block_length": L, "n_blocks": by_length[L][1],
            "by_length": {k: v[0] for k, v in by_length.items()}}


def startup_sensitivity(t: Sequence[float], y: Sequence[float], startups: Sequence[float], t_stop: float,
                        block_lengths: Sequence[float] = BLOCK_LENGTHS) -> list[dict]:
    """The time mean and its block standard error of y over (s, t_stop] for each start-up time s [s] in ``startups``.

    Shows whether the start-up transient is over: the mean should not drift as s grows.
    """
    return [dict(block_standard_error(t, y, s, t_stop, block_lengths), startup=float(s)) for s in startups
            if s < t_stop]


def ratio_stderr(a: float, a_stderr: float, b: float, b_stderr: float) -> float:
    """Standard error of the ratio a / b of two independent means from their standard errors (first order):
    (a / b) sqrt((SE_a / a)^2 + (SE_b / b)^2), in the ratio's unit."""
    return (a / b) * math.hypot(a_stderr / a, b_stderr / b)
