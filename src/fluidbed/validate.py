"""Validation of the similarity law on a small simulated bed (``fluidbed validate similarity``).

One real bed -- glass spheres d_O = 1 mm, 2600 kg/m^3, in air (1.205 kg/m^3, 1.8e-5 Pa s), a
0.032 x 0.012 x 0.2 m slab, 10 240 real particles (a static bed ~0.024 m high), gas grid 4 x 50
(cells 8 mm wide, 4 mm high: 8 mm high cells did not resolve the dense layer on the distributor at
K = 1, see docs/validation/similarity/) -- is simulated at K = 1, 2, 4 with both similarity methods
(docs/physics.md §3; at K = 1 the two methods are the same run). For each (K, method):

(a) the packed bed (:func:`fluidbed.bed.create_bed`, cached; one bed per K serves both methods);
(b) packed-branch pressure drops at U0 = 0.2, 0.4, 0.6 U_mf(Wen-Yu), particles free, fitted by
    dP = a U + b U^2 and intersected with the bed's buoyant weight per area -> U_mf; this is done
    in the slab of the fluidized runs and in the same bed made wider and deeper (``UMF_BED``: 16 d
    across both ways at K = 4), whose U_mf is the one the criterion uses -- a bed a few diameters
    across packs loosely against its walls, which moves U_mf by itself;
(c) a fluidized run at one U0 for every K, 2 x max(U_mf(Wen-Yu), the U_mf fitted at K = 1) (this
    slab packs looser than Wen-Yu's deep beds, so 2 U_mf(Wen-Yu) would barely fluidize it):
    time-mean dP (minus the gas head) over a window after a start-up transient, with a
    block-average standard error; each such run is a checkpointed run folder
    (``OUTDIR/runs/K{K}_{method}/``), so a longer window continues it and a stopped one is
    continued by the same call;
(d) the wall time per simulated second of that run and its particle count;
(e) where the weight goes in each fluidized run (pressure drop, distributor load, the gas's inertia) and,
    for sensitivity branches of the fluidized runs (``fluidbed run --from``, e.g. a finer gas grid), the
    same numbers beside their source.

Then the ratios to K = 1 (pass: dP within 3 %, U_mf in the larger box within 10 %), the exponent of wall time per
simulated second against K (ideal 4.5), and "Table 2 of fluidbed": the paper's bed at
K = 1, 4, 8, 16, 32 with nominal counts and loads extrapolated from this machine's measured cost.

Walls: frictionless (particle-wall mu = 0) for every run, so that the side walls carry no
weight in the fluidized runs and all runs start from the same packed bed; particle-particle
friction is the Tsuji value 0.3. All pressures are in Pa, velocities in m/s, times in s.

The pure functions (fits, block averages, the power law, the paper's table) are unit-tested in
``tests/test_validate.py``; :func:`validate_similarity` runs the simulations.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .case import Case, CaseError, case_from_dict
from .correlations import G, sphere_volume, umf_wen_yu
from .machine import load_average, machine_info, uptime
from .similarity import scale

__all__ = [
    "validate_similarity",
    "write_report",
    "similarity_case",
    "paper_case",
    "fit_packed_branch",
    "umf_from_fit",
    "time_mean",
    "block_standard_error",
    "fit_power_law",
    "distributor_pressure_extrapolations",
    "startup_sensitivity",
    "fit_step_cost",
    "paper_table",
    "ratio_checks",
    "default_window",
    "REAL_BED",
    "UMF_BED",
    "PAPER_COUNT",
    "PAPER_LOADS",
    "DP_TOLERANCE",
    "UMF_TOLERANCE",
]

REAL_BED = {
    "diameter": 1.0e-3,
    "density": 2600.0,
    "gas_density": 1.205,
    "gas_viscosity": 1.8e-5,
    "lx": 0.032,
    "ly": 0.012,
    "lz": 0.2,
    "count": 10_240,
    "nx": 4,
    "nz": 50,
    "seed": 2024,
    "settle_time": 0.3,
}
"""The real bed of the validation (SI units); count = 10 240 gives N_L = N_O / K^3 exactly at K = 2, 4."""

UMF_BED = {"lx": 0.064, "ly": 0.064, "count": 108_928}
"""Changes to ``REAL_BED`` for the U_mf criterion: a box 0.064 x 0.064 m across (64 d at K = 1, 16 d at
K = 4) with the same static height (108 928 real particles: N_O / K^3 exact at K = 2, 4). In the
0.032 x 0.04 m box used before (8 x 10 d at K = 4) the looser packing along the walls raised U_mf at
K = 4 by 11 % against K = 1; widening the box to 16 d brought U_mf(K = 4) / U_mf(K = 2) from 1.09 to
1.05 (docs/validation/similarity/)."""

PAPER_COUNT = 1_228_800_000
"""Nominal real particle count of the paper's bed (Table 2, K = 1)."""

PAPER_LOADS = {1: 1.0, 4: 1.0 / 388.0, 16: 1.0 / 150_000.0}
"""The paper's measured load ratios (Table 2)."""

PAPER_KS = (1, 4, 8, 16, 32)

DP_TOLERANCE = 0.03
"""Allowed relative difference of the fluidized pressure drop from K = 1."""

UMF_TOLERANCE = 0.10
"""Allowed relative difference of U_mf from K = 1."""

PACKED_FRACTIONS = (0.2, 0.4, 0.6)
"""Packed-branch superficial velocities as fractions of U_mf(Wen-Yu)."""

PACKED_RUN = 0.04
"""Simulated time of each packed-branch run after the gas start [s]."""

PACKED_AVERAGE = 0.01
"""The packed-branch dP is the time mean over the last this many seconds of its run [s]."""

FLUIDIZED_FACTOR = 2.0
"""Fluidized runs at U0 = this times U_mf(Wen-Yu)."""

STARTUP = 0.15
"""Start-up transient of the fluidized runs, not averaged [s]."""

SENSITIVITY_STARTUPS = (0.15, 0.3, 0.45, 0.6)
"""Later start-ups tried on the stored series, to see whether the transient is over [s]."""

BLOCK_LENGTHS = (0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.28, 2.56, 5.12)
"""Block lengths tried for the standard error of a time mean [s] (:func:`block_standard_error`)."""

MIN_BLOCKS = 10
"""A block length is used for the standard error only if the window holds at least this many blocks."""

LONGEST_BLOCKS = 3
"""The standard error is the largest over this many of the longest usable block lengths."""

_FORMAT = 1


# ---------------------------------------------------------------------------- pure functions
def default_window(K: float) -> float:
    """Averaging window of the fluidized run at scale K [s]: 1.5 K, at most 6 s (1.5, 3, 6 at K = 1, 2, 4).

    The cost of a simulated second falls like K^-4.5, so the cheaper runs at larger K average longer.
    The bed slugs with a period of ~0.3 s, so 1.5 s at K = 1 holds only ~5 slugs (SE ~6 %).
    """
    return float(min(1.5 * K, 6.0))


def fit_packed_branch(speeds: Sequence[float], drops: Sequence[float]) -> tuple[float, float]:
    """Least-squares (a, b) of dP = a U + b U^2 (Ergun's form, no constant) [Pa s/m, Pa s^2/m^2]."""
    u = np.asarray(speeds, dtype=float)
    dp = np.asarray(drops, dtype=float)
    if u.shape != dp.shape or u.size < 2:
        raise ValueError("fit_packed_branch: needs at least two (U, dP) pairs of equal length")
    a, b = np.linalg.lstsq(np.column_stack([u, u * u]), dp, rcond=None)[0]
    return float(a), float(b)


def umf_from_fit(a: float, b: float, weight: float) -> float:
    """The U > 0 where a U + b U^2 equals the bed weight per area ``weight`` [m/s] (NaN if there is none)."""
    if abs(b) < 1e-12 * max(abs(a), 1e-300):
        return weight / a if a > 0 else float("nan")
    disc = a * a + 4.0 * b * weight
    if disc < 0.0:
        return float("nan")
    roots = [(-a + s * math.sqrt(disc)) / (2.0 * b) for s in (1.0, -1.0)]
    positive = [r for r in roots if r > 0.0]
    return min(positive) if positive else float("nan")


def _weights(t: np.ndarray) -> np.ndarray:
    """Time weights of samples taken at the ends of steps: the step lengths (the first: the next one's)."""
    if t.size == 1:
        return np.ones(1)
    w = np.diff(t)
    return np.concatenate([[w[0]], w])


def time_mean(t: Sequence[float], y: Sequence[float], t_start: float = -math.inf, t_stop: float = math.inf) -> float:
    """Time-weighted mean of samples y(t) with t_start < t <= t_stop (each sample weighted by its step)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    w = _weights(t)
    keep = (t > t_start) & (t <= t_stop)
    if not keep.any():
        raise ValueError(f"time_mean: no samples in ({t_start}, {t_stop}]")
    return float(np.sum(w[keep] * y[keep]) / np.sum(w[keep]))


def block_standard_error(t: Sequence[float], y: Sequence[float], t_start: float, t_stop: float,
                         block_lengths: Sequence[float] = BLOCK_LENGTHS, min_blocks: int = MIN_BLOCKS,
                         longest: int = LONGEST_BLOCKS) -> dict:
    """Standard error of the time mean of y over (t_start, t_stop] from block averages.

    For each block length L with at least ``min_blocks`` whole blocks in the window, the window
    is cut into n = floor(window / L) equal blocks and SE_L = std(block means, ddof=1) / sqrt(n).
    (lengths that leave a block without a sample are skipped; ``t`` ascending). SE_L is right once
    the blocks are longer than the correlation time. Blocks shorter than that
    mislead either way: positively correlated blocks make SE_L too small, and in an oscillating
    signal (a slugging bed) blocks shorter than the period make it too large, because the mean of
    an oscillation over a long window falls like 1/window, not 1/sqrt(window). So the error returned
    is the largest SE_L over the ``longest`` longest block lengths that keep ``min_blocks`` blocks
    (the largest of several, as one SE_L from 10-20 blocks is itself uncertain by ~20 %).
    Returns {"mean", "stderr", "block_length", "n_blocks", "by_length": {L: SE_L}}.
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
    """The time mean and its block standard error of y over (s, t_stop] for each start-up time s in ``startups``.

    Shows whether the start-up transient is over: the mean should not drift as s grows.
    """
    return [dict(block_standard_error(t, y, s, t_stop, block_lengths), startup=float(s)) for s in startups
            if s < t_stop]


def distributor_pressure_extrapolations(p: np.ndarray, head: float, weight: float) -> dict:
    """Time-mean (pressure at the distributor - gas head) / weight from gas frames, two ways [-].

    ``p`` (frames, nx, nz) [Pa] is the cell-centred pressure (outlet 0) at z = (k + 1/2) dz. The
    distributor (z = 0) lies half a cell below the first node: "linear" extrapolates from two rows,
    1.5 p_0 - 0.5 p_1 (the package's :meth:`GasSolver.pressure_drop`; exact for a uniform gradient),
    "quadratic" from three, (15 p_0 - 10 p_1 + 3 p_2) / 8 (exact for a gradient that changes
    linearly). Their difference measures how much the bottom half-cell's pressure is uncertain
    where the bed is denser towards the distributor.
    """
    rows = np.asarray(p, dtype=float).mean(axis=(0, 1))
    linear = 1.5 * rows[0] - 0.5 * rows[1]
    quadratic = (15.0 * rows[0] - 10.0 * rows[1] + 3.0 * rows[2]) / 8.0
    return {"linear": float((linear - head) / weight), "quadratic": float((quadratic - head) / weight)}


def fit_power_law(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares fit of log y = log c + p log x; returns (p, c)."""
    lx = np.log(np.asarray(x, dtype=float))
    ly = np.log(np.asarray(y, dtype=float))
    if lx.size < 2 or np.ptp(lx) == 0.0:
        raise ValueError("fit_power_law: needs at least two distinct x")
    p, logc = np.polyfit(lx, ly, 1)
    return float(p), float(math.exp(logc))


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


def paper_case(count: int = PAPER_COUNT) -> Case:
    """The paper's bed (Table 1) as a case: 1 x 0.037 x 2 m, glass 0.29 mm / 2610 kg/m^3, air, nominal count."""
    return case_from_dict({
        "name": "paper_bed",
        "domain": {"lx": 1.0, "ly": 0.037, "lz": 2.0},
        "particles": {"diameter": 0.29e-3, "density": 2610.0, "count": count},
        "gas": {"u0": 0.322, "density": 1.205, "viscosity": 1.8e-5, "nx": 100, "nz": 200},
        "similarity": {"count_mode": "nominal"},
    })


def paper_table(particle_steps_per_s: float, step_cost: tuple[float, float] | None = None,
                Ks: Sequence[int] = PAPER_KS) -> list[dict]:
    """Table 2 of fluidbed: the paper's bed at each K, nominal count 1 228 800 000 / K^3 and its loads.

    The DEM step is that of :func:`fluidbed.similarity.scale` (t_c / 20 of the virtual particle).
    Loads [wall seconds per simulated second] are extrapolated: "constant" at a fixed cost per
    particle-step (``particle_steps_per_s``), "overhead" (when ``step_cost`` = (a, b) is given) at
    a + b N seconds per step. Ratios are to K = 1 of the same model; the paper's measured ratio
    is given where it has one, and the ideal K^-4.5 always.
    """
    case = paper_case()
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
            "paper_ratio": PAPER_LOADS.get(K),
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


def ratio_checks(results: dict[tuple[float, str], dict], dp_tol: float = DP_TOLERANCE,
                 umf_tol: float = UMF_TOLERANCE) -> list[dict]:
    """Ratios to K = 1 of the fluidized dP and of U_mf, with pass/fail.

    ``results[(K, method)]`` holds "dp", "dp_stderr" and "umf" (and optionally "umf_run_box", a
    second U_mf reported beside the first without a verdict); K = 1 may be stored under either
    method (or "both") and is the reference for every method. The ratio's error is propagated
    from the two standard errors; "dp_decided" says whether the verdict on dP holds at 2 standard
    errors (|ratio - 1| + 2 SE <= tol for a pass, |ratio - 1| - 2 SE > tol for a fail).
    """
    ref = next((v for (K, m), v in results.items() if K == 1), None)
    if ref is None:
        raise ValueError("ratio_checks: no K = 1 result")
    out = []
    for (K, method), r in sorted(results.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        if K == 1:
            continue
        dp_ratio = r["dp"] / ref["dp"]
        dp_err = dp_ratio * math.hypot(r["dp_stderr"] / r["dp"], ref["dp_stderr"] / ref["dp"])
        umf_ratio = r["umf"] / ref["umf"]
        out.append({
            "K": K, "method": method,
            "dp_ratio": dp_ratio, "dp_ratio_stderr": dp_err, "dp_pass": bool(abs(dp_ratio - 1.0) <= dp_tol),
            "dp_decided": bool(abs(dp_ratio - 1.0) + 2.0 * dp_err <= dp_tol or abs(dp_ratio - 1.0) - 2.0 * dp_err > dp_tol),
            "umf_ratio": umf_ratio, "umf_pass": bool(abs(umf_ratio - 1.0) <= umf_tol),
        })
        if "umf_run_box" in r and "umf_run_box" in ref:
            out[-1]["umf_run_box_ratio"] = r["umf_run_box"] / ref["umf_run_box"]
    return out


# ---------------------------------------------------------------------------- the simulations
def similarity_case(K: float = 1.0, method: str = "fluid", u0: float = 0.0, bed: dict | None = None) -> Case:
    """The validation's real bed (``REAL_BED``, overridable via ``bed``) at scale K with ``method`` and inflow u0."""
    b = dict(REAL_BED, **(bed or {}))
    return case_from_dict({
        "name": "similarity_small",
        "description": "similarity validation: 1 mm glass in air, 0.032 x 0.012 x 0.2 m slab",
        "domain": {"lx": b["lx"], "ly": b["ly"], "lz": b["lz"]},
        "particles": {"diameter": b["diameter"], "density": b["density"], "count": b["count"], "seed": b["seed"]},
        "contact": {"stiffness": 800.0, "restitution": 0.9, "friction": 0.3},
        "walls": {"restitution": 0.9, "friction": 0.0},
        "gas": {"u0": float(u0), "nx": b["nx"], "nz": b["nz"], "density": b["gas_density"],
                "viscosity": b["gas_viscosity"]},
        "time": {"settle_time": b["settle_time"]},
        "similarity": {"K": float(K), "method": method, "count_mode": "nominal"},
    })


class _Recorder:
    """A reporter that keeps (t, dP - gas head) after every gas step."""

    def __init__(self, head: float):
        self.head = head
        self.t: list[float] = []
        self.dp: list[float] = []

    def start(self, sim) -> None:
        pass

    def update(self, sim) -> None:
        self.t.append(sim.time)
        self.dp.append(sim.pressure_drop() - self.head)

    def finish(self, sim) -> None:
        pass


def _series_interval(window: float) -> float:
    """Sampling interval of the stored dP and height series of a fluidized run [s]: 2 ms, or window / 2500
    for windows over 5 s (2 ms resolves the ~0.3 s slugs; 2500 samples keep results.json small)."""
    return max(0.002, window / 2500.0)


def _decimate(t: list[float], y: list[float], dt: float) -> tuple[list[float], list[float]]:
    """Every sample at least ``dt`` after the last one kept (for storage and plots)."""
    ts, ys, last = [], [], -math.inf
    for a, b in zip(t, y):
        if a - last >= dt - 1e-12:
            ts.append(round(a, 6))
            ys.append(round(b, 4))
            last = a
    return ts, ys


def _bed_info(K: float, method: str, bed_spec: dict, log: Callable[[str], None]):
    """(the packed bed, the scaled case at U0 = 0, the run's fixed numbers) for one (K, method)."""
    from .bed import create_bed
    from .simulation import StepProgress

    scaled0 = scale(similarity_case(K, method, 0.0, bed_spec))
    case0 = scaled0.case
    area = case0.domain.lx * case0.domain.ly
    t0 = time.perf_counter()
    log(f"K = {K:g} ({method}): packed bed of {scaled0.count} particles (cached after the first time)")
    bed = create_bed(scaled0, use_cache=True, progress=StepProgress(f"settling K = {K:g}", every_seconds=30.0))
    n = bed.n
    solids = n * float(sphere_volume(scaled0.diameter))
    static_height = float(np.quantile(bed.pos[:, 2] + bed.radius, 0.99))
    info = {
        "K": K, "method": method, "count": int(n), "diameter": scaled0.diameter,
        "gas_density": scaled0.gas_density, "gas_viscosity": scaled0.gas_viscosity,
        "drag_diameter": scaled0.drag_diameter, "dt": scaled0.dt,
        "cell_over_d": case0.domain.lx / case0.gas.nx / scaled0.diameter,
        "depth_over_d": case0.domain.ly / scaled0.diameter,
        "static_height": static_height, "static_height_over_d": static_height / scaled0.diameter,
        "static_solids_fraction": solids / (area * static_height),
        # buoyant weight per area: what the gas carries in a fluidized bed with frictionless walls
        "weight_Pa": (scaled0.particle_density - scaled0.gas_density) * G * solids / area,
        "mass_weight_Pa": scaled0.particle_density * G * solids / area,
        "gas_head_Pa": scaled0.gas_density * G * case0.domain.lz,
        "umf_wen_yu": float(umf_wen_yu(scaled0.drag_diameter, scaled0.particle_density,
                                       scaled0.gas_density, scaled0.gas_viscosity)),
        "bed_wall_s": time.perf_counter() - t0,
    }
    return bed, info


def _packed(K: float, method: str, u_wy: float, bed_spec: dict, log: Callable[[str], None]) -> dict:
    """(a), (b) for one (K, method): the bed's numbers and the packed-branch fit (JSON-ready)."""
    from .simulation import Simulation

    bed, out = _bed_info(K, method, bed_spec, log)
    head, weight = out["gas_head_Pa"], out["weight_Pa"]
    speeds = [f * u_wy for f in PACKED_FRACTIONS]
    drops, packed_wall = [], 0.0
    for u in speeds:
        sim = Simulation(scale(similarity_case(K, method, u, bed_spec)), bed=bed)
        rec = _Recorder(head)
        sim.add_reporter(rec)
        t0 = time.perf_counter()
        sim.run(PACKED_RUN)
        packed_wall += time.perf_counter() - t0
        drops.append(time_mean(rec.t, rec.dp, PACKED_RUN - PACKED_AVERAGE))
        log(f"K = {K:g} ({method}): packed U0 = {u:.4f} m/s: dP = {drops[-1]:.2f} Pa "
            f"(weight {weight:.2f} Pa)")
    a, b = fit_packed_branch(speeds, drops)
    umf = umf_from_fit(a, b, weight)
    out["packed"] = {"speeds": speeds, "drops": drops, "a": a, "b": b, "umf": umf, "run": PACKED_RUN,
                     "average_last": PACKED_AVERAGE, "wall_s": packed_wall}
    log(f"K = {K:g} ({method}): U_mf = {umf:.4f} m/s (Wen-Yu {u_wy:.4f})")
    return out


FLUIDIZED_FRAMES = {"frame_interval": 0.05, "particle_frame_interval": 1.0}
"""Frame intervals of the fluidized run folders [s] (the pressure drop is in the bed series, written every gas step)."""


class ValidationStopped(RuntimeError):
    """A signal stopped a run of the validation; its run folder keeps a checkpoint and the same call continues it."""

    def __init__(self, run_dir: Path, time_s: float, signal_name: str):
        super().__init__(f"{run_dir}: stopped by a signal ({signal_name}) at t = {time_s:.6g} s")
        self.signal_name = signal_name


def fluidized_case(K: float, method: str, u0: float, t_end: float, bed: dict | None = None) -> Case:
    """The fluidized run's case: :func:`similarity_case` at inflow ``u0`` run to ``t_end`` [s], sparse frames."""
    data = json.loads(similarity_case(K, method, u0, bed).model_dump_json())
    data["name"] = f"similarity_K{K:g}_{method}"
    data["time"].update(t_end=float(t_end), **FLUIDIZED_FRAMES)
    return case_from_dict(data)


def _window_stats(run_dir: Path, info: dict, u0: float, gas_density: float, head: float, t_start: float,
                  t_stop: float, sample: float | None = None) -> dict:
    """The fluidized numbers of a run folder over (t_start, t_stop] [s] (JSON-ready): mean dP - gas head
    with its block standard error, the distributor load, the gas inertia estimate, the distributor pressure
    extrapolated two ways, the bed height, and (when ``sample`` is given) the series sampled every
    ``sample`` s. ``info``: the bed's
    numbers (:func:`_bed_info`); ``u0`` [m/s], ``gas_density`` [kg/m^3] and the gas head [Pa]: the run's."""
    from .io.frames import read_frames

    weight = info["weight_Pa"]
    frames = read_frames(run_dir, groups=("bed", "gas"))
    bed_series, gas_frames = frames["bed"], frames["gas"]
    t = bed_series["time"].tolist()
    dp = (bed_series["pressure_drop"] - head).tolist()
    h = bed_series["height"].tolist()
    load = bed_series["distributor_load"].tolist()
    stats = block_standard_error(t, dp, t_start, t_stop)
    height = time_mean(t, h, t_start, t_stop)
    load_mean = time_mean(t, load, t_start, t_stop)
    in_frames = (gas_frames["time"] > t_start) & (gas_frames["time"] <= t_stop + 1e-9)
    # None when the window holds no gas frame (a window shorter than the frame interval)
    inverse_eps_bottom = gas_inertia = dp_frames = None
    if in_frames.any():
        inverse_eps_bottom = float(np.mean(1.0 / gas_frames["eps"][in_frames][:, :, 0]))
        gas_inertia = gas_density * u0**2 * (inverse_eps_bottom - 1.0) / weight
        dp_frames = distributor_pressure_extrapolations(gas_frames["p"][in_frames], head, weight)
    in_window = [y for x, y in zip(t, dp) if t_start < x <= t_stop]
    out = {
        "dp": stats["mean"], "dp_stderr": stats["stderr"], "block_length": stats["block_length"],
        "n_blocks": stats["n_blocks"], "stderr_by_block_length": stats["by_length"],
        "dp_over_weight": stats["mean"] / weight, "dp_std": float(np.std(in_window)),
        "distributor_load": load_mean, "distributor_load_over_weight": load_mean / weight,
        "inverse_eps_bottom": inverse_eps_bottom, "gas_inertia_over_weight": gas_inertia,
        "dp_frames_over_weight": dp_frames,
        "bed_height_mean": height, "expansion": height / info["static_height"],
    }
    if sample is not None:
        ts, dps = _decimate(t, dp, sample)
        _, hs = _decimate(t, h, sample)
        out["series"] = {"t": ts, "dp": dps, "height": hs, "interval": sample}
    return out


def _fluidized(K: float, method: str, u_f: float, window: float, startup: float, bed_spec: dict,
               run_dir: Path, log: Callable[[str], None]) -> dict:
    """(c), (d) for one (K, method): the fluidized run's mean dP, its error and its wall time (JSON-ready).

    The run lives in ``run_dir`` (checkpointed): a longer window later continues it, and a run
    stopped by a signal continues where it stopped (:func:`fluidbed.runner.ensure_run`).
    """
    from .io.checkpoint import read_checkpoint
    from .io.run_folder import RunFolder
    from .runner import ensure_run

    _, info = _bed_info(K, method, bed_spec, log)  # makes (or finds) the cached bed the run starts from
    weight = info["weight_Pa"]
    t_end = startup + window
    load_before, uptime_before = load_average(), uptime()
    log(f"K = {K:g} ({method}): fluidized run at U0 = {u_f:.4f} m/s to t = {t_end:.3f} s in {run_dir} "
        f"(average over {startup:g}-{t_end:.3f} s); {uptime_before}")
    run = ensure_run(fluidized_case(K, method, u_f, t_end, bed_spec), run_dir, t_end, progress=False, figures=False)
    if not run["finished"]:
        raise ValidationStopped(run_dir, run["time"], run["stopped_by"])
    load_after, uptime_after = load_average(), uptime()
    folder = RunFolder(run_dir)
    state = read_checkpoint(folder / folder.CHECKPOINT)
    steps, gas_steps, t_run = int(state["dem_n_steps"]), int(state["n_advances"]), float(state["time"])
    cost = folder.cost()
    wall = cost["wall_s"]
    n = info["count"]
    stats = _window_stats(run_dir, info, u_f, info["gas_density"], info["gas_head_Pa"], startup, t_end,
                          _series_interval(window))
    out = {
        "u0": u_f, "startup": startup, "window": window, "t_end": t_run, "run_dir": str(run_dir), **stats,
        "gas_steps": gas_steps, "dem_steps": steps, "substeps_mean": steps / max(gas_steps, 1),
        "wall_s": wall, "run_legs": len(cost["legs"]), "simulated_s": t_run,
        "wall_per_simulated_s": wall / t_run,
        "particle_steps_per_s": n * steps / wall, "seconds_per_step": wall / steps,
        "loadavg_before": load_before, "loadavg_after": load_after,
        "uptime_before": uptime_before, "uptime_after": uptime_after,
    }
    log(f"K = {K:g} ({method}): dP = {stats['dp']:.2f} +- {stats['dp_stderr']:.2f} Pa = "
        f"{stats['dp'] / weight:.4f} x weight; {wall:.1f} s wall for {t_run:.3f} s simulated "
        f"({wall / t_run:.1f} s/s, {n * steps / wall:.3g} particle-steps/s, {len(cost['legs'])} leg(s)); "
        f"{uptime_after}")
    return out


BRANCH_SETTLE = 0.25
"""A sensitivity branch is averaged from this long after its branch point [s] (the gas adjusts in ~0.1 s)."""


def _branch(branch: Path, runs: dict, outdir: Path, log: Callable[[str], None], settle: float = BRANCH_SETTLE) -> dict:
    """The fluidized numbers of a sensitivity branch of one of the fluidized runs (``fluidbed run --from``),
    from ``settle`` [s] after its branch point to its end, beside its source over the same interval when
    the source covers it (JSON-ready)."""
    from .io.run_folder import RunFolder

    folder = RunFolder(branch)
    origin = folder.branch_origin()
    sources = {(outdir / "runs" / f"K{k[0]:g}_{k[1]}").resolve(): k for k in runs}
    if origin is None or origin[0].resolve() not in sources:
        raise CaseError(f"--sensitivity {branch}: not a branch of a fluidized run of this validation (make one "
                        f"with fluidbed run --from {outdir / 'runs' / 'K1_both'} -o {branch} --set ...)")
    source, t_branch, changes = origin
    key = sources[source.resolve()]
    info = runs[key]
    case = folder.case()
    scaled = scale(case)
    t_stop = float(folder.summary(required=True)["time"])
    t_start = t_branch + settle
    stats = _window_stats(branch, info, case.gas.u0, scaled.gas_density, scaled.gas_density * G * case.domain.lz,
                          t_start, t_stop)
    src = runs[key]["fluidized"]
    beside = None
    if src["t_end"] >= t_stop - 1e-9:
        beside = _window_stats(source, info, src["u0"], info["gas_density"], info["gas_head_Pa"], t_start, t_stop)
    log(f"sensitivity {branch} (of K{key[0]:g}_{key[1]}, {changes}): dP = {stats['dp_over_weight']:.4f} x weight")
    return {"run": str(branch), "source": f"K{key[0]:g}_{key[1]}", "K": key[0], "label": key[1], "changes": changes,
            "t_branch": t_branch, "t_start": t_start, "t_end": t_stop, "stats": stats, "source_same_interval": beside}


def _stored(path: Path, settings: dict, reuse: bool):
    if reuse and path.exists():
        stored = json.loads(path.read_text(encoding="utf-8"))
        if stored.get("settings") == json.loads(json.dumps(settings)):
            return stored["result"]
    return None


def _store(path: Path, settings: dict, result: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"settings": settings, "result": result}, indent=1), encoding="utf-8")
    os.replace(tmp, path)


def validate_similarity(outdir: str | Path = "docs/validation/similarity", Ks: Sequence[float] = (1, 2, 4),
                        methods: Sequence[str] = ("fluid", "drag"), t_fluidized: float | dict | None = None,
                        progress: bool = True, startup: float = STARTUP, reuse: bool = True,
                        threads: int | None = None, benchmark_path: str | Path | None = None,
                        bed: dict | None = None, umf_bed: dict | None = UMF_BED,
                        sensitivity: Sequence[str | Path] = (), command: str | None = None) -> dict:
    """Simulate the small bed at each K and method, compare with K = 1, time it, and write the report.

    First the packed beds and packed branches of every (K, method) (U_mf), then the fluidized
    runs at one U0 for all: FLUIDIZED_FACTOR x the larger of U_mf(Wen-Yu) and the fitted U_mf
    at K = 1 (the similarity law keeps U0). ``t_fluidized``: the averaging window [s] after
    ``startup`` -- a number (every K), a dict {K: window}, or None for :func:`default_window`.
    K = 1 runs once (the two methods are the same law there) and must be among ``Ks``.
    ``umf_bed``: changes to the bed (after ``bed``) for a second packed branch whose U_mf the
    criterion uses (None: the U_mf of the fluidized runs' bed is used). ``sensitivity``: branch run
    folders of the fluidized runs (``fluidbed run --from OUTDIR/runs/K1_both -o BRANCH --set ...``),
    each reported from BRANCH_SETTLE after its branch point beside its source.
    ``threads``: numba threads for the runs (None: numba's default). Each part of each
    (K, method) is stored in ``outdir/runs/`` and, with ``reuse``, not run again when its
    settings are unchanged. Writes ``outdir/{README.md, results.json, similarity.png,
    timing.md}`` (and the timing page to ``benchmark_path`` when given). Returns the results
    (as in results.json).
    """
    import numba

    outdir = Path(outdir)
    (outdir / "runs").mkdir(parents=True, exist_ok=True)
    Ks = sorted(float(K) for K in Ks)
    if 1.0 not in Ks:
        raise ValueError("validate_similarity: K = 1 must be among Ks (it is the reference)")
    for m in methods:
        if m not in ("fluid", "drag"):
            raise ValueError(f"validate_similarity: unknown method {m!r} (allowed: fluid, drag)")
    if threads is not None:
        numba.set_num_threads(int(threads))
    bed_spec = dict(bed or {})
    real = dict(REAL_BED, **bed_spec)
    umf_spec = None if umf_bed is None else dict(bed_spec, **umf_bed)
    u_wy = float(umf_wen_yu(real["diameter"], real["density"], real["gas_density"], real["gas_viscosity"]))

    def log(msg: str) -> None:
        if progress:
            print(f"[validate similarity {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    def window_of(K: float) -> float:
        if t_fluidized is None:
            return default_window(K)
        if isinstance(t_fluidized, dict):
            return float(t_fluidized.get(K, t_fluidized.get(int(K), default_window(K))))
        return float(t_fluidized)

    started = time.perf_counter()
    t_start = _dt.datetime.now().astimezone()
    uptime_start = uptime()
    pairs = [(K, m, "both" if K == 1.0 else m) for K in Ks for m in (methods[:1] if K == 1.0 else methods)]
    base = {"format": _FORMAT, "bed": real, "packed_fractions": list(PACKED_FRACTIONS),
            "packed_run": PACKED_RUN, "packed_average": PACKED_AVERAGE}
    runs: dict[tuple[float, str], dict] = {}

    def packed(K: float, method: str, label: str, spec: dict, name: str) -> dict:
        settings = dict(base, bed=dict(REAL_BED, **spec), K=K, method=method)
        path = outdir / "runs" / f"K{K:g}_{label}.{name}.json"
        result = _stored(path, settings, reuse)
        if result is None:
            result = _packed(K, method, u_wy, spec, log)
            _store(path, settings, result)
        else:
            log(f"K = {K:g} ({label}): {name} branch reused from {path}")
        return result

    for K, method, label in pairs:
        runs[(K, label)] = dict(packed(K, method, label, bed_spec, "packed"), label=label)
        if umf_spec is not None:
            runs[(K, label)]["umf_box"] = packed(K, method, label, umf_spec, "umf_box.packed")
    umf_ref = runs[(1.0, "both")]["packed"]["umf"]
    u_f = FLUIDIZED_FACTOR * max(u_wy, umf_ref if math.isfinite(umf_ref) else 0.0)
    log(f"fluidized runs at U0 = {u_f:.4f} m/s = {FLUIDIZED_FACTOR:g} x max(U_mf Wen-Yu {u_wy:.4f}, "
        f"U_mf fitted at K = 1 {umf_ref:.4f})")
    for K, method, label in pairs:
        settings = dict(base, K=K, method=method, u0=u_f, window=window_of(K), startup=startup,
                        threads=numba.get_num_threads(), block_lengths=list(BLOCK_LENGTHS),
                        min_blocks=MIN_BLOCKS, longest_blocks=LONGEST_BLOCKS)
        path = outdir / "runs" / f"K{K:g}_{label}.fluidized.json"
        result = _stored(path, settings, reuse)
        if result is None:
            result = _fluidized(K, method, u_f, window_of(K), startup, bed_spec,
                                outdir / "runs" / f"K{K:g}_{label}", log)
            _store(path, settings, result)
        else:
            log(f"K = {K:g} ({label}): fluidized run reused from {path}")
        runs[(K, label)]["fluidized"] = result
    results = _summarise(runs, methods, u_wy, real, startup, umf_spec and dict(REAL_BED, **umf_spec))
    results["sensitivity"] = [_branch(Path(b), runs, outdir, log) for b in sensitivity]
    results["settings"]["fluidized_u0"] = u_f
    results["settings"]["numba_threads"] = numba.get_num_threads()
    results["date"] = t_start.isoformat(timespec="seconds")
    results["total_wall_s"] = time.perf_counter() - started
    results["uptime_start"] = uptime_start
    results["uptime_end"] = uptime()
    results["machine"] = machine_info()
    results["command"] = command or (
        f"fluidbed validate similarity  (equivalently: python -c \"from fluidbed.validate import "
        f"validate_similarity; validate_similarity('{outdir}')\")")
    write_report(results, outdir, benchmark_path, log)
    log(f"done in {results['total_wall_s'] / 60:.1f} min; wrote {outdir}")
    return results


def write_report(results: dict, outdir: str | Path, benchmark_path: str | Path | None = None,
                 log: Callable[[str], None] = lambda m: None) -> None:
    """Write results.json, similarity.png, timing.md and README.md of ``results`` into ``outdir``.

    Hand-written notes kept across regenerations: ``outdir/discussion.md`` (appended to the README)
    and ``outdir/timing_notes.md`` (appended to the timing page), when they exist.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    for key, name in (("discussion", "discussion.md"), ("timing_notes", "timing_notes.md")):
        if (outdir / name).exists():
            results[key] = (outdir / name).read_text(encoding="utf-8")
    try:
        _figure(results, outdir / "similarity.png")
        results["figure"] = "similarity.png"
    except Exception as exc:  # noqa: BLE001 - the numbers are on disk; the figure can be remade
        log(f"warning: the figure failed: {type(exc).__name__}: {exc}")
    timing = _timing_markdown(results)
    (outdir / "timing.md").write_text(timing, encoding="utf-8")
    if benchmark_path is not None:
        Path(benchmark_path).parent.mkdir(parents=True, exist_ok=True)
        Path(benchmark_path).write_text(timing, encoding="utf-8")
    (outdir / "README.md").write_text(_readme(results), encoding="utf-8")
    (outdir / "results.json").write_text(json.dumps(results, indent=1), encoding="utf-8")


def _summarise(runs: dict, methods: Sequence[str], u_wy: float, real: dict, startup: float,
               umf_bed: dict | None = None) -> dict:
    ref_key = (1.0, "both")
    table = {}
    for k, r in runs.items():
        table[k] = {"dp": r["fluidized"]["dp"], "dp_stderr": r["fluidized"]["dp_stderr"], "umf": r["packed"]["umf"]}
        if "umf_box" in r:
            table[k].update(umf=r["umf_box"]["packed"]["umf"], umf_run_box=r["packed"]["umf"])
    checks = ratio_checks(table)
    timing = {}
    for m in methods:
        pts = [(1.0, runs[ref_key])] + [(k[0], r) for k, r in runs.items() if k[1] == m and k[0] != 1.0]
        pts.sort(key=lambda p: p[0])
        if len(pts) >= 2:
            p, c = fit_power_law([q[0] for q in pts], [q[1]["fluidized"]["wall_per_simulated_s"] for q in pts])
            timing[m] = {"Ks": [q[0] for q in pts], "exponent": -p, "prefactor": c,
                         "wall_per_simulated_s": [q[1]["fluidized"]["wall_per_simulated_s"] for q in pts]}
    all_runs = list(runs.values())
    step_cost = fit_step_cost([r["count"] for r in all_runs], [r["fluidized"]["seconds_per_step"] for r in all_runs])
    throughput_k1 = runs[ref_key]["fluidized"]["particle_steps_per_s"]
    paper = paper_table(throughput_k1, step_cost)
    # the same averages with later start-ups, from the stored 2 ms series (not the full-resolution samples)
    sensitivity = []
    for k, r in sorted(runs.items()):
        f, series = r["fluidized"], r["fluidized"]["series"]
        for row in startup_sensitivity(series["t"], series["dp"], SENSITIVITY_STARTUPS, f["t_end"]):
            sensitivity.append({"key": f"K{k[0]:g}_{k[1]}", "K": k[0], "label": k[1], "startup": row["startup"],
                                "dp": row["mean"], "dp_stderr": row["stderr"],
                                "dp_over_weight": row["mean"] / r["weight_Pa"]})
    for row in sensitivity:
        ref = next(x for x in sensitivity if x["K"] == 1.0 and x["startup"] == row["startup"])
        row["ratio_to_K1"] = row["dp"] / ref["dp"]
        row["ratio_stderr"] = row["ratio_to_K1"] * math.hypot(row["dp_stderr"] / row["dp"],
                                                              ref["dp_stderr"] / ref["dp"])
    return {
        "format": _FORMAT,
        "real_bed": dict(real, umf_wen_yu=u_wy),
        "umf_bed": umf_bed,
        "settings": {"packed_fractions": list(PACKED_FRACTIONS), "packed_run": PACKED_RUN,
                     "packed_average": PACKED_AVERAGE, "fluidized_factor": FLUIDIZED_FACTOR, "startup": startup,
                     "block_lengths": list(BLOCK_LENGTHS), "min_blocks": MIN_BLOCKS,
                     "longest_blocks": LONGEST_BLOCKS, "dp_tolerance": DP_TOLERANCE,
                     "umf_tolerance": UMF_TOLERANCE, "walls": "frictionless (particle-wall mu = 0), e = 0.9",
                     "contact": "k = 800 N/m, e = 0.9, mu_f = 0.3", "gas_side_walls": "no-slip"},
        "runs": [dict(r, key=f"K{k[0]:g}_{k[1]}") for k, r in sorted(runs.items())],
        "checks": checks,
        "all_pass": all(c["dp_pass"] and c["umf_pass"] for c in checks),
        "timing": timing,
        "step_cost": {"overhead_s": step_cost[0], "per_particle_s": step_cost[1],
                      "throughput_k1_particle_steps_per_s": throughput_k1},
        "paper_table": paper,
        "startup_sensitivity": sensitivity,
    }


# ---------------------------------------------------------------------------- report
def _frac(x: float | None) -> str:
    if x is None or not math.isfinite(x) or x <= 0:
        return "--"
    return f"1/{1.0 / x:,.0f}" if x < 1 else f"{x:.3g}"


def _dur(s: float) -> str:
    for unit, size in (("years", 3.156e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= size:
            return f"{s / size:,.3g} {unit}"
    return f"{s:.3g} s"


def _run_table(results: dict) -> list[str]:
    lines = ["| K | method | N | d [mm] | cell/d | depth/d | static height/d | weight [Pa] | U_mf fit [m/s] "
             "| U_mf / Wen-Yu | fluidized dP [Pa] | dP / weight | distributor load / weight | window [s] "
             "| expansion H/H0 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        f, p = r["fluidized"], r["packed"]
        load = f.get("distributor_load_over_weight")
        lines.append(
            f"| {r['K']:g} | {r['label']} | {r['count']:,} | {1e3 * r['diameter']:.0f} | {r['cell_over_d']:.0f} "
            f"| {r['depth_over_d']:.0f} | {r['static_height_over_d']:.1f} | {r['weight_Pa']:.2f} "
            f"| {p['umf']:.4f} | {p['umf'] / r['umf_wen_yu']:.3f} | {f['dp']:.2f} ± {f['dp_stderr']:.2f} "
            f"| {f['dp_over_weight']:.4f} | {'—' if load is None else f'{load:.4f}'} "
            f"| {f['startup']:g}–{f['startup'] + f['window']:.2f} | {f['expansion']:.2f} |")
    return lines


def _check_table(results: dict) -> list[str]:
    box = results.get("umf_bed") is not None
    lines = ["| K | method | dP / dP(K=1) | within 3 %? | decided at 2 SE? | U_mf / U_mf(K=1)" + (" (larger box)" if box else "")
             + " | within 10 %? |" + (" U_mf / U_mf(K=1) in the fluidized runs' slab (no verdict) |" if box else ""),
             "|---|---|---|---|---|---|---|" + ("---|" if box else "")]
    for c in results["checks"]:
        lines.append(f"| {c['K']:g} | {c['method']} | {c['dp_ratio']:.4f} ± {c['dp_ratio_stderr']:.4f} "
                     f"| {'pass' if c['dp_pass'] else '**fail**'} | {'yes' if c.get('dp_decided') else 'no'} "
                     f"| {c['umf_ratio']:.4f} "
                     f"| {'pass' if c['umf_pass'] else '**fail**'} |"
                     + (f" {c['umf_run_box_ratio']:.4f} |" if box else ""))
    return lines


def _balance_table(results: dict) -> list[str]:
    """Where the weight goes in each fluidized run: gas pressure drop, distributor, gas inertia."""
    lines = ["| K | method | ρf,L [kg/m³] | dP / weight | distributor load / weight | mean 1/ε in the bottom cells "
             "| gas inertia ρf,L U0² (⟨1/ε⟩ − 1) / weight | sum / weight "
             "| dP / weight from the gas frames: linear, quadratic extrapolation to the distributor |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        f = r["fluidized"]
        if f.get("gas_inertia_over_weight") is None or f.get("distributor_load_over_weight") is None:
            continue
        total = f["dp_over_weight"] + f["distributor_load_over_weight"] + f["gas_inertia_over_weight"]
        ex = f.get("dp_frames_over_weight")
        lines.append(f"| {r['K']:g} | {r['label']} | {r['gas_density']:.3f} | {f['dp_over_weight']:.4f} "
                     f"| {f['distributor_load_over_weight']:.4f} | {f['inverse_eps_bottom']:.3f} "
                     f"| {f['gas_inertia_over_weight']:.4f} | {total:.4f} "
                     f"| {'—' if ex is None else '{linear:.4f}, {quadratic:.4f}'.format(**ex)} |")
    return lines


def _branch_table(results: dict) -> list[str]:
    """The sensitivity branches beside their sources; ratios to the K = 1 branch with the same changes."""
    rows = results.get("sensitivity") or []
    lines = ["| branch | of | changes | interval [s] | dP / weight | distributor load / weight | gas inertia / weight "
             "| sum | dP / weight, frames: linear, quadratic | dP / dP(K=1 branch) | source over the same interval: dP, load, sum |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        st, b = r["stats"], r["source_same_interval"]
        ref = next((x for x in rows if x["K"] == 1.0 and x["changes"] == r["changes"]), None)
        ratio = "—" if ref is None else f"{st['dp'] / ref['stats']['dp']:.4f}"
        ex = st.get("dp_frames_over_weight") or {}
        total = st["dp_over_weight"] + st["distributor_load_over_weight"] + (st["gas_inertia_over_weight"] or 0.0)
        same = "—"
        if b is not None:
            same = (f"{b['dp_over_weight']:.4f}, {b['distributor_load_over_weight']:.4f}, "
                    f"{b['dp_over_weight'] + b['distributor_load_over_weight'] + (b['gas_inertia_over_weight'] or 0.0):.4f}")
        lines.append(f"| `{Path(r['run']).name}` | {r['source']} | {r['changes']} | {r['t_start']:.2f}–{r['t_end']:.2f} "
                     f"| {st['dp_over_weight']:.4f} ± {st['dp_stderr'] / (st['dp'] / st['dp_over_weight']):.4f} "
                     f"| {st['distributor_load_over_weight']:.4f} | {(st['gas_inertia_over_weight'] or 0.0):.4f} "
                     f"| {total:.4f} | {ex.get('linear', math.nan):.4f}, {ex.get('quadratic', math.nan):.4f} "
                     f"| {ratio} | {same} |")
    return lines


def _block_table(results: dict) -> list[str]:
    """SE of each run's mean dP / weight by block length, the one used in bold."""
    lengths = sorted({float(L) for r in results["runs"] for L in r["fluidized"]["stderr_by_block_length"]})
    lines = ["| run | window [s] | " + " | ".join(f"{L:g} s" for L in lengths) + " |",
             "|---|---|" + "---|" * len(lengths)]
    for r in results["runs"]:
        f = r["fluidized"]
        by = {float(L): v for L, v in f["stderr_by_block_length"].items()}
        cells = []
        for L in lengths:
            if L not in by:
                cells.append("")
            else:
                cell = f"{by[L] / r['weight_Pa']:.4f}"
                cells.append(f"**{cell}**" if f["block_length"] is not None and L == float(f["block_length"]) else cell)
        lines.append(f"| K{r['K']:g}_{r['label']} | {f['window']:g} | " + " | ".join(cells) + " |")
    return lines


def _umf_box_table(results: dict) -> list[str]:
    lines = ["| K | method | N | width/d | depth/d | static height/d | static solids fraction | weight [Pa] "
             "| a [Pa s/m] | b [Pa s²/m²] | U_mf fit [m/s] | U_mf / Wen-Yu |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        u = r["umf_box"]
        p = u["packed"]
        lines.append(f"| {r['K']:g} | {r['label']} | {u['count']:,} | {results['umf_bed']['lx'] / u['diameter']:.0f} "
                     f"| {u['depth_over_d']:.0f} "
                     f"| {u['static_height_over_d']:.1f} | {u['static_solids_fraction']:.3f} | {u['weight_Pa']:.2f} "
                     f"| {p['a']:.1f} | {p['b']:.1f} | {p['umf']:.4f} | {p['umf'] / u['umf_wen_yu']:.3f} |")
    return lines


def _sensitivity_table(results: dict) -> list[str]:
    rows = results.get("startup_sensitivity", [])
    starts = sorted({r["startup"] for r in rows})
    keys = list(dict.fromkeys(r["key"] for r in rows))
    lines = ["| run | " + " | ".join(f"start-up {s:g} s" for s in starts) + " |",
             "|---|" + "---|" * len(starts)]
    for key in keys:
        cells = []
        for s in starts:
            r = next((x for x in rows if x["key"] == key and x["startup"] == s), None)
            if r is None:
                cells.append("--")
            elif r["K"] == 1.0:
                cells.append(f"{r['dp_over_weight']:.3f} ± {r['dp_stderr'] / (r['dp'] / r['dp_over_weight']):.3f}")
            else:
                cells.append(f"{r['dp_over_weight']:.3f} ({r['ratio_to_K1']:.3f} ± {r['ratio_stderr']:.3f})")
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def _timing_table(results: dict) -> list[str]:
    lines = ["| K | method | N | DEM dt [s] | DEM steps per gas step | wall time per simulated second [s] "
             "| ratio to K = 1 | ideal K^-4.5 | particle-steps / s | load avg before → after |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    ref = next(r for r in results["runs"] if r["K"] == 1.0)["fluidized"]["wall_per_simulated_s"]
    for r in results["runs"]:
        f = r["fluidized"]
        la = lambda v: " / ".join(f"{x:.2f}" for x in v) if v else "?"  # noqa: E731
        lines.append(f"| {r['K']:g} | {r['label']} | {r['count']:,} | {r['dt']:.3g} | {f['substeps_mean']:.1f} "
                     f"| {f['wall_per_simulated_s']:.4g} | {_frac(f['wall_per_simulated_s'] / ref)} "
                     f"| {_frac(r['K'] ** -4.5)} | {f['particle_steps_per_s']:.3g} "
                     f"| {la(f['loadavg_before'])} → {la(f['loadavg_after'])} |")
    return lines


def _exponent_lines(results: dict) -> list[str]:
    out = []
    for m, t in results["timing"].items():
        out.append(f"- method **{m}**: wall time per simulated second ∝ K^-{t['exponent']:.2f} "
                   f"(log-log least squares over K = {', '.join(f'{k:g}' for k in t['Ks'])}); ideal 4.5.")
    return out


def _grid(results: dict) -> str:
    return f"{results['real_bed']['nx']} × {results['real_bed']['nz']}"


def _paper_lines(results: dict) -> list[str]:
    sc = results["step_cost"]
    grid = _grid(results)
    lines = ["| K | d [mm] | nominal count | DEM dt [s] | depth/d "
             "| load, constant cost [wall per simulated s] | ratio "
             "| load, overhead + per-particle [wall per simulated s] | ratio | ideal K^-4.5 | paper (measured) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["paper_table"]:
        lines.append(
            f"| {r['K']} | {1e3 * r['diameter']:.2f} | {r['count']:,} | {r['dt']:.3g} | {r['depth_over_d']:.1f} "
            f"| {_dur(r['load_constant_s'])} (extrapolated) | {_frac(r['load_constant_ratio'])} "
            f"| {_dur(r['load_overhead_s'])} (extrapolated) | {_frac(r['load_overhead_ratio'])} "
            f"| {_frac(r['ideal_ratio'])} | {_frac(r['paper_ratio']) if r['paper_ratio'] else '--'} |")
    lines += [
        "",
        f"Constant cost: {sc['throughput_k1_particle_steps_per_s']:.3g} particle-steps per wall second, "
        "measured in the K = 1 fluidized run (10 240 particles, gas included). Overhead + per-particle: "
        f"wall time per DEM step = {sc['overhead_s'] * 1e6:.3g} µs + {sc['per_particle_s'] * 1e9:.3g} ns × N, "
        "fitted (relative least squares) to all fluidized runs. Both are extrapolations far outside the "
        f"measured range (N ≤ 10 240 here; the gas grid here is {grid}, the paper's far larger), so the "
        "overhead term's share of the paper's bed is indicative only.",
    ]
    return lines


def _timing_markdown(results: dict) -> str:
    m = results["machine"]
    lines = [
        "# Similarity law: wall time against K (small bed)",
        "",
        f"Made by `{results['command']}` on {results['date']}.",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores (numba threads: {m['numba_threads']}); "
        f"python {m['python']}, numba {m['numba']}, numpy {m['numpy']}, fluidbed {m['fluidbed']}.",
        "",
        "**Other work may have shared the machine during these runs** (another run of this validation beside "
        "it, test suites); the load averages (1, 5, 15 min) before and after each timed run are in the table, "
        "and `uptime` "
        f"at the start and the end of the whole validation was: `{results['uptime_start']}` → "
        f"`{results['uptime_end']}`. Other work on the machine slows a timing by an amount that varies from run "
        "to run (this process itself counts 1.0 of the load); compare the load columns before comparing numbers.",
        "",
        "Timed: the fluidized run only (`time.perf_counter()` around `Simulation.run`, bed creation "
        "excluded, JIT already warm from the packed-branch runs), start-up transient and averaging window "
        f"together. The bed: 1 mm glass, 10 240 real particles, 0.032 × 0.012 × 0.2 m, gas grid {_grid(results)}, "
        f"U0 = {results['settings']['fluidized_u0']:.3f} m/s; numba threads: {results['settings']['numba_threads']}.",
        "",
        *_timing_table(results),
        "",
        *_exponent_lines(results),
        "",
        "The paper: load ratio 1/388 at K = 4 and 1/150 000 at K = 16 (ideal 1/512 and 1/262 144).",
        "",
        "## Table 2 of fluidbed: the paper's bed (1 × 0.037 m, 1 m static bed, glass 0.29 mm)",
        "",
        *_paper_lines(results),
        "",
    ]
    if results.get("timing_notes"):
        lines += ["## Notes", "", results["timing_notes"].strip(), ""]
    return "\n".join(lines)


def _readme(results: dict) -> str:
    real = results["real_bed"]
    umf_bed = results.get("umf_bed")
    d_largest = real["diameter"] * max(r["K"] for r in results["runs"])
    ok = [c for c in results["checks"] if c["dp_pass"] and c["umf_pass"]]
    verdict = ("All criteria pass." if results["all_pass"] else
               f"{len(ok)} of {len(results['checks'])} (K, method) pairs pass both criteria; see below.")
    lines = [
        "# Validation: the similarity law on a small simulated bed",
        "",
        f"Made by: `{results['command']}` ({results['date']}; this call took {results['total_wall_s'] / 60:.1f} min "
        "of wall time on a shared 2-core machine, reusing any cached beds and stored runs). Numbers: `results.json` (per run: `runs/`); figure: `similarity.png`; "
        "timing: `timing.md` (also `benchmarks/similarity_timing.md`).",
        "",
        "The issue: one small bed at K = 1, 2 and 4 gives the same fluidized pressure drop within 3 % and the same "
        "U_mf within 10 %, with both methods (`fluid`: the paper's law, ρf,L = K ρf, μL = K² μ; `drag`: coarse "
        "graining, the gas unchanged, β at the real diameter). At K = 1 the two methods are the same law, so "
        "K = 1 is one run, the reference of both.",
        "",
        f"**Verdict: {verdict}**",
        "",
        "## The bed",
        "",
        f"- real particles: glass d = {real['diameter'] * 1e3:g} mm, {real['density']:g} kg/m³, "
        f"{real['count']:,} of them (N_L = N_O/K³ exactly: 1 280 at K = 2, 160 at K = 4); air "
        f"{real['gas_density']} kg/m³, {real['gas_viscosity']} Pa s; U_mf (Wen–Yu) = {real['umf_wen_yu']:.4f} m/s.",
        f"- box {real['lx']} × {real['ly']} × {real['lz']} m (lid on), gas grid {_grid(results)} "
        f"(cells {real['lx'] / real['nx'] * 1e3:g} mm wide, {real['lz'] / real['nz'] * 1e3:g} mm high), "
        "no-slip gas side walls, uniform inflow.",
        "- contact: k = 800 N/m, e = 0.9, μf = 0.3 (particles); walls e = 0.9 and **frictionless**, so the walls "
        "carry no weight when the bed is fluidized (and one packed bed per K serves every run).",
        "- weight line: the buoyant weight per area, (ρp − ρf,L) g V_solids / A (differs from M g / A by "
        "ρf,L/ρp ≤ 0.2 %). Pressure drops are the distributor pressure minus the outlet pressure, minus the gas "
        "head ρf,L g lz.",
        f"- (b) packed branch: U0 = {', '.join(f'{f:g}' for f in results['settings']['packed_fractions'])} × "
        f"U_mf(Wen–Yu), particles free, {results['settings']['packed_run']} s runs from the packed bed at rest, "
        f"dP = mean over the last {results['settings']['packed_average']} s; fit dP = aU + bU², U_mf where the "
        "fit meets the weight line.",
        f"- (c) fluidized: U0 = {results['settings']['fluidized_u0']:.4f} m/s = "
        f"{results['settings']['fluidized_factor']:g} × max(U_mf Wen–Yu, U_mf fitted at K = 1), the same at every K "
        f"(the law keeps U0); time mean after a "
        f"{results['settings']['startup']:g} s start-up; standard error from block means: the largest over the "
        f"{results['settings'].get('longest_blocks', 3)} longest of the block lengths "
        f"{', '.join(f'{b:g}' for b in results['settings']['block_lengths'])} s that leave ≥ "
        f"{results['settings'].get('min_blocks', 10)} blocks (blocks shorter than the ~0.3 s slug period "
        "overstate the error of a long mean of an oscillation; see the table of SE by block length below).",
        *([] if umf_bed is None else [
            f"- (b') U_mf criterion: the same packed branch in the same bed made wider and deeper, "
            f"{umf_bed['lx']} × {umf_bed['ly']} × {umf_bed['lz']} m with "
            f"{umf_bed['count']:,} real particles (the same static height), so that the box is "
            f"{umf_bed['lx'] / d_largest:.0f} × {umf_bed['ly'] / d_largest:.0f} "
            f"diameters across at the largest K. In the fluidized runs' slab ({real['lx'] / d_largest:.0f} × "
            f"{real['ly'] / d_largest:.0f} d there) the bed packs "
            "looser against its walls and U_mf rises with K for that reason alone (both columns are in the "
            "pass/fail table)."]),
        "",
        "## Results",
        "",
        *_run_table(results),
        "",
        "## Pass / fail (ratios to K = 1)",
        "",
        *_check_table(results),
        "",
        *([] if umf_bed is None else [
            "### U_mf in the larger box", "", *_umf_box_table(results), ""]),
        "### Where the weight goes (time means over each window)",
        "",
        "With frictionless walls the bed's buoyant weight is carried by the gas pressure drop and by the "
        "distributor's contact force (its elastic part, `DEMSystem.wall_normal_load`), less the pressure "
        "the gas regains slowing from U0/ε in the bottom cells to U0 at the outlet, ρf,L U0² (⟨1/ε⟩ − 1) "
        "(an estimate from the gas frames). The fluid law multiplies that last term by K "
        "(`fluidbed scale`'s \"ρf U0² / bed weight per area\"; tests/test_coupling.py's frozen lattice); "
        "the drag method keeps it.",
        "",
        *_balance_table(results),
        "",
        *([] if not results.get("sensitivity") else [
            "### Sensitivity branches",
            "",
            "Branches of the fluidized runs (`fluidbed run --from OUTDIR/runs/RUN -o BRANCH --set ...`), averaged "
            f"from {BRANCH_SETTLE:g} s after the branch point to their end; their source beside them over the same "
            "interval where it covers it (else see the tables above, over the source's whole window).",
            "",
            *_branch_table(results),
            ""]),
        "### Standard error of the mean dP / weight by block length",
        "",
        "The one used in bold; blank: fewer than the minimum number of blocks.",
        "",
        *_block_table(results),
        "",
        "### Does the start-up matter? (the same averages with later start-ups)",
        "",
        "Recomputed from the stored series (one sample per 2 ms, or per window/2500 for longer windows; "
        "`runs/*.fluidized.json`), dP / weight and, "
        "in brackets, the ratio to K = 1 with the same start-up (± its standard error):",
        "",
        *_sensitivity_table(results),
        "",
        "![pressure drop against velocity, time series, wall time against K](similarity.png)",
        "",
        "## Cost",
        "",
        *_timing_table(results),
        "",
        *_exponent_lines(results),
        "",
        "(Load averages: the machine was shared with other work; see `timing.md`.)",
        "",
        "## Table 2 of fluidbed: the paper's bed at K = 1 … 32",
        "",
        *_paper_lines(results),
        "",
    ]
    if results.get("discussion"):
        lines += ["## Discussion", "", results["discussion"].strip(), ""]
    return "\n".join(lines)


def _figure(results: dict, path: Path) -> None:
    """Four panels: (a) dP against U, (b) the fluidized dP series, (c) their running means, (d) cost against K."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = results["runs"]
    weight = runs[0]["weight_Pa"]
    u_wy = results["real_bed"]["umf_wen_yu"]
    startup = results["settings"]["startup"]
    colors = {1.0: "black", 2.0: "tab:blue", 4.0: "tab:red", 8.0: "tab:green"}
    styles = {"both": "-", "fluid": "--", "drag": ":"}
    markers = {"both": "o", "fluid": "s", "drag": "^"}

    def label(r):
        return f"K = {r['K']:g}" + (" (both methods)" if r["label"] == "both" else f", {r['label']}")

    fig, axes = plt.subplots(2, 2, figsize=(15, 10.5))
    ax = axes[0, 0]
    u = np.linspace(0.0, 1.15 * max(r["packed"]["umf"] for r in runs if math.isfinite(r["packed"]["umf"])), 100)
    offsets = np.linspace(-0.04, 0.04, len(runs))
    for r, off in zip(runs, offsets):
        c, ls, mk = colors.get(r["K"], "gray"), styles[r["label"]], markers[r["label"]]
        p, f = r["packed"], r["fluidized"]
        fill = "white" if r["label"] == "drag" else c
        fit = p["a"] * u + p["b"] * u * u
        keep = fit <= 1.1 * weight
        ax.plot(u[keep], fit[keep], ls, color=c, lw=1.2)
        ax.plot(p["speeds"], p["drops"], mk, color=c, mfc=fill, ms=6, label=label(r))
        ax.errorbar([f["u0"] + off], [f["dp"]], yerr=[2 * f["dp_stderr"]], fmt=mk, color=c, mfc=fill, ms=7,
                    capsize=3)
        ax.plot([p["umf"]], [r["weight_Pa"]], "|", color=c, ms=16, mew=2)
    ax.plot([], [], "|", color="0.3", ms=12, mew=2, label="fitted U_mf (fit meets the weight)")
    ax.axhline(weight, color="0.4", lw=1, label=f"buoyant weight / area = {weight:.1f} Pa")
    ax.axhspan(weight * (1 - DP_TOLERANCE), weight * (1 + DP_TOLERANCE), color="0.88", zorder=0, label="weight ± 3 %")
    ax.axvline(u_wy, color="tab:purple", lw=1, ls="-.", label=f"U_mf Wen–Yu = {u_wy:.3f} m/s")
    u_f = max(r["fluidized"]["u0"] for r in runs)
    ax.annotate("fluidized runs:\ntime mean ± 2 SE\n(spread sideways)", (u_f - 0.02, 0.62 * weight), ha="center",
                fontsize=8, color="0.25")
    ax.set_xlim(0, u_f + 0.12)
    ax.set_ylim(0, 1.25 * weight)
    ax.set_xlabel("superficial velocity U0 [m/s]")
    ax.set_ylabel("pressure drop − gas head [Pa]")
    ax.set_title("(a) packed branch: points, fit aU + bU² (extended to the weight)", fontsize=10)
    ax.legend(fontsize=7.5, loc="upper left")

    ax = axes[0, 1]
    t_short = min(min(r["fluidized"]["t_end"] for r in runs), 3.0)
    for r in runs:
        sr = r["fluidized"]["series"]
        tt, yy = np.asarray(sr["t"]), np.asarray(sr["dp"]) / r["weight_Pa"]
        keep = tt <= t_short
        ax.plot(tt[keep], yy[keep], styles[r["label"]], color=colors.get(r["K"], "gray"), lw=0.8, alpha=0.8,
                label=label(r))
    ax.axhline(1.0, color="0.4", lw=1)
    ax.axvline(startup, color="0.5", ls="--", lw=1)
    ax.text(startup, 0.05, " averaging starts", fontsize=8, color="0.3")
    ax.set_xlim(0, t_short)
    ax.set_ylim(0, 2.2)
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("(pressure drop − gas head) / buoyant weight")
    ax.set_title(f"(b) fluidized runs at U0 = {results['settings']['fluidized_u0']:.3f} m/s: slugging "
                 f"(first {t_short:.2f} s of each)", fontsize=10)
    ax.legend(fontsize=7.5, loc="upper right", ncol=2)

    ax = axes[1, 0]
    ref = next(r for r in runs if r["K"] == 1.0)
    for r in runs:
        sr, f = r["fluidized"]["series"], r["fluidized"]
        tt, yy = np.asarray(sr["t"]), np.asarray(sr["dp"]) / r["weight_Pa"]
        keep = tt > startup
        w = _weights(tt)[keep]
        running = np.cumsum(w * yy[keep]) / np.cumsum(w)
        ax.plot(tt[keep], running, styles[r["label"]], color=colors.get(r["K"], "gray"), lw=1.4,
                label=f"{label(r)}: {f['dp_over_weight']:.3f} ± {f['dp_stderr'] / r['weight_Pa']:.3f}")
    m1 = ref["fluidized"]["dp_over_weight"]
    ax.axhspan(m1 * (1 - DP_TOLERANCE), m1 * (1 + DP_TOLERANCE), color="0.88", zorder=0,
               label="K = 1 final mean ± 3 %")
    ax.axhline(1.0, color="0.4", lw=1)
    ax.set_ylim(0.7, 1.15)
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("running time mean of dP / weight since the start-up")
    ax.set_title("(c) convergence of the time means (final value ± SE in the legend)", fontsize=10)
    ax.legend(fontsize=7.5, loc="lower right")

    ax = axes[1, 1]
    t1 = ref["fluidized"]["wall_per_simulated_s"]
    for m, t in results["timing"].items():
        ax.loglog(t["Ks"], t["wall_per_simulated_s"], markers[m] + styles[m],
                  color="tab:blue" if m == "fluid" else "tab:orange", mfc="white" if m == "drag" else None, ms=8,
                  label=f"{m}: measured, fit ∝ K^-{t['exponent']:.2f}")
    kk = np.array([1.0, max(max(t["Ks"]) for t in results["timing"].values())])
    ax.loglog(kk, t1 * kk**-4.5, color="0.5", lw=1, label="ideal ∝ K^-4.5 (from K = 1)")
    sc = results["step_cost"]
    k_model = np.geomspace(1.0, kk[-1], 30)
    n_model = ref["count"] / k_model**3
    dt_model = ref["dt"] * k_model**1.5
    ax.loglog(k_model, (sc["overhead_s"] + sc["per_particle_s"] * n_model) / dt_model, color="tab:green", lw=1,
              ls="-.", label=f"model {sc['overhead_s'] * 1e6:.0f} µs + {sc['per_particle_s'] * 1e9:.0f} ns × N per step")
    ax.set_xlabel("K")
    ax.set_ylabel("wall time per simulated second [s]")
    ax.set_title(f"(d) cost of the fluidized run ({results['machine']['cores']}-core shared machine, "
                 f"{results['settings'].get('numba_threads', '?')} numba thread(s))", fontsize=10)
    ax.set_xticks(sorted(set(kk.tolist() + [2.0])))
    ax.get_xaxis().set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.get_xaxis().set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Similarity law on a small bed: 1 mm glass in air, 10 240 real particles, 0.032 × 0.012 × 0.2 m slab",
                 fontsize=12)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
