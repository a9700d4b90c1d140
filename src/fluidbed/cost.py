"""The cost model: wall time per simulated second of a bed at other scale factors K and particle counts.

A run's measured cost is :meth:`fluidbed.io.run_folder.RunFolder.cost` (wall seconds per simulated
second, from its legs). Two models carry a measurement to other beds:

- *constant cost per particle-step*: wall time per simulated second = N / dt / R, with R the
  measured particle-steps per wall second. N ~ K^-3 and dt ~ K^1.5 (docs/physics.md §3), so the load
  falls exactly as K^-4.5;
- *overhead + per-particle*: wall time per DEM step = a + b N (a [s] the fixed part of a step: the
  gas, the bookkeeping; b [s] the cost of one particle), fitted by :func:`fit_step_cost` to runs of
  several sizes; per simulated second (a + b N) / dt, which falls slower than K^-4.5 once a dominates.

:func:`extrapolate_cost` applies both to a case at several K through :func:`fluidbed.similarity.scale`.
All times in s.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .case import Case
from .similarity import scale

__all__ = ["fit_step_cost", "extrapolate_cost"]


def fit_step_cost(counts: Sequence[float], seconds_per_step: Sequence[float]) -> tuple[float, float]:
    """(overhead [s], cost per particle [s]) of wall time per DEM step = overhead + per_particle N.

    Least squares on the relative residuals (each run counts alike whatever its size); a negative
    overhead is clipped to zero (and the per-particle cost refitted through the origin).
    """
    n = np.asarray(counts, dtype=float)
    s = np.asarray(seconds_per_step, dtype=float)
    A = np.column_stack([np.ones_like(n), n]) / s[:, None]
    a, b = np.linalg.lstsq(A, np.ones_like(s), rcond=None)[0]
    if a < 0.0:
        a, b = 0.0, float(np.sum(n / s) / np.sum((n / s) ** 2))
    return float(a), float(b)


def extrapolate_cost(case: Case, Ks: Sequence[float], particle_steps_per_s: float,
                     step_cost: tuple[float, float] | None = None) -> list[dict]:
    """``case`` scaled to each K in ``Ks`` (:func:`fluidbed.similarity.scale`, its count mode) and its extrapolated loads.

    Each row: K, the virtual diameter [m], count, DEM step dt [s], steps per simulated second,
    particle-steps per simulated second, ``load_constant_s`` [wall s per simulated s] at a constant
    ``particle_steps_per_s``, ``ideal_ratio`` K^-4.5 and ``depth_over_d`` (the box depth in virtual
    diameters); with ``step_cost`` = (a, b) [s] also ``load_overhead_s`` = (a + b N) / dt. Then the
    ratios of each load to that of the case at K = 1 (``load_constant_ratio``, ``load_overhead_ratio``).
    """
    base = scale(case, 1.0)
    rows = []
    for K in Ks:
        sc = scale(case, float(K))
        steps = 1.0 / sc.dt
        row = {
            "K": K,
            "diameter": sc.diameter,
            "count": sc.count,
            "dt": sc.dt,
            "steps_per_s": steps,
            "particle_steps_per_sim_s": sc.count * steps,
            "load_constant_s": sc.count * steps / particle_steps_per_s,
            "ideal_ratio": float(K) ** -4.5,
            "depth_over_d": case.domain.ly / sc.diameter,
        }
        if step_cost is not None:
            row["load_overhead_s"] = steps * (step_cost[0] + step_cost[1] * sc.count)
        rows.append(row)
    for key in ("load_constant_s", "load_overhead_s"):
        if key in rows[0]:
            ref = (base.count / base.dt) / particle_steps_per_s if key == "load_constant_s" else \
                (step_cost[0] + step_cost[1] * base.count) / base.dt
            for row in rows:
                row[key.replace("_s", "_ratio")] = row[key] / ref
    return rows
