"""Least-squares fits used in the validation studies: the packed-bed pressure drop and power laws.

- :func:`fit_packed_branch`: dP = a U + b U^2 (Ergun's form, no constant; docs/physics.md §2) through
  measured (superficial velocity [m/s], pressure drop [Pa]) pairs, and :func:`umf_from_fit`, the
  velocity where that fit carries the bed's weight per area (the minimum fluidization velocity);
- :func:`fit_power_law`: y = c x^p on log-log axes (e.g. wall time per simulated second against K).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["fit_packed_branch", "umf_from_fit", "fit_power_law"]


def fit_packed_branch(speeds: Sequence[float], drops: Sequence[float]) -> tuple[float, float]:
    """Least-squares (a, b) of dP = a U + b U^2 (Ergun's form, no constant) [Pa s/m, Pa s^2/m^2]
    from superficial velocities U [m/s] and pressure drops dP [Pa]."""
    u = np.asarray(speeds, dtype=float)
    dp = np.asarray(drops, dtype=float)
    if u.shape != dp.shape or u.size < 2:
        raise ValueError("fit_packed_branch: needs at least two (U, dP) pairs of equal length")
    a, b = np.linalg.lstsq(np.column_stack([u, u * u]), dp, rcond=None)[0]
    return float(a), float(b)


def umf_from_fit(a: float, b: float, weight: float) -> float:
    """The U > 0 [m/s] where a U + b U^2 equals the bed weight per area ``weight`` [Pa] (NaN if there is none;
    the smaller root where there are two)."""
    if abs(b) < 1e-12 * max(abs(a), 1e-300):
        return weight / a if a > 0 else float("nan")
    disc = a * a + 4.0 * b * weight
    if disc < 0.0:
        return float("nan")
    roots = [(-a + s * math.sqrt(disc)) / (2.0 * b) for s in (1.0, -1.0)]
    positive = [r for r in roots if r > 0.0]
    return min(positive) if positive else float("nan")


def fit_power_law(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares fit of log y = log c + p log x; returns (p, c) (c in y's unit at x = 1)."""
    lx = np.log(np.asarray(x, dtype=float))
    ly = np.log(np.asarray(y, dtype=float))
    if lx.size < 2 or np.ptp(lx) == 0.0:
        raise ValueError("fit_power_law: needs at least two distinct x")
    p, logc = np.polyfit(lx, ly, 1)
    return float(p), float(math.exp(logc))
