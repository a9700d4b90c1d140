"""The paper study's driver: run (resumably) the paper's bed at scale K, analyse it, and set it beside the paper.

The embedded case ``paper_pseudo2d`` (the paper's Table 1) at scale K is run into a run
folder -- resumably: a later call with a longer ``t_end`` continues the run from its checkpoint --
then analysed by :func:`fluidbed.analysis.report.analyze_run` (bubbles with eps >= 0.8 and 0.85
crossing 0.8 m with D_b >= 0.13 m, after a start-up transient) and reported next to the paper
(:mod:`.report`; the paper's numbers: :mod:`.reference`):

- Table 2: particle counts, time steps and cost at K = 1, 4, 8, 16, 32, with this run's measured
  wall time per simulated second (all legs of the run, :meth:`fluidbed.io.run_folder.RunFolder.cost`);
- Table 3: mean bubble diameter, rise velocity and frequency against the experiment and the
  paper's K = 4 and K = 16, accepted when within 15 % of the experiment;
- Darton's bubble diameter and the consistency number f_b (pi D_b^2 / 4) / (U0 - U_mf);
- the mean pressure drop against the bed weight M g / A.

:func:`validate_paper` takes the case, so the tests run the whole pipeline on a tiny bed. Uses
fluidbed's public API only.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from pathlib import Path
from typing import Sequence

from ...analysis.options import velocity_window_problem
from ...analysis.report import analyze_run
from ...case import Case, CaseError
from ...correlations import G, bubble_diameter_darton, umf_wen_yu
from ...io.run_folder import RunFolder
from ...machine import load_average, machine_info, uptime
from ...runner import ensure_run
from ...similarity import DEM_THROUGHPUT, report, scale
from .reference import (
    HEIGHT,
    MIN_DIAMETER,
    PAPER_COUNT,
    PAPER_KS,
    PAPER_LOADS,
    PAPER_TABLE3,
    SENSITIVITY_SETTLE,
    T_START,
    TABLE3_QUANTITIES,
    THRESHOLDS,
    TOLERANCE,
    TRACER_DT,
    VELOCITY_WINDOW,
)
from .report import write_report

__all__ = ["validate_paper", "table2", "table3", "cross_checks", "pressure_check", "sensitivity"]


def table2(case: Case, K_run: float, wall_per_simulated_s: float | None = None) -> list[dict]:
    """Table 2 of fluidbed: ``case`` at K = 1, 4, 8, 16, 32 and ``K_run``: counts, step and cost.

    ``count`` is :func:`fluidbed.similarity.report`'s estimate (filling to the case's bed height at
    solids fraction 0.6), ``count_nominal`` the paper's 1 228 800 000 / K^3; ``estimated_wall_per_simulated_s``
    [s] is N / dt / DEM_THROUGHPUT; ``measured_wall_per_simulated_s`` [s] is given at K_run only, with its
    ratio to the estimate at K = 1 (``measured_load``, to set beside the paper's measured load). A K at
    which the virtual particles do not fit the box gets a row with only ``K`` and ``error``.
    """
    rows = []
    for K in sorted({1.0, float(K_run), *map(float, PAPER_KS)}):
        try:
            q = report(scale(case, K))["quantities"]
        except ValueError as exc:
            rows.append({"K": K, "error": str(exc)})
            continue
        rows.append({
            "K": K, "diameter": q["diameter"]["virtual"], "count": q["count"]["virtual"],
            "count_nominal": round(PAPER_COUNT / K**3), "dt": q["dt"]["virtual"],
            "estimated_wall_per_simulated_s": q["cost_per_second"]["virtual"],
            "estimated_load": q["cost_ratio"]["virtual"], "ideal_load": K**-4.5,
            "paper_load": PAPER_LOADS.get(int(K)) if K.is_integer() else None,
            "measured_wall_per_simulated_s": wall_per_simulated_s if K == float(K_run) else None,
        })
    ref = rows[0]["estimated_wall_per_simulated_s"]  # K = 1
    for r in rows:
        m = r.get("measured_wall_per_simulated_s")
        r["measured_load"] = None if m is None else m / ref
    return rows


def table3(bubbles: dict | None, tolerance: float = TOLERANCE) -> list[dict]:
    """Table 3 rows for one threshold's bubble statistics (``analyze_run``'s ``bubbles``; None: no statistics).

    Each row: quantity, unit, experiment, paper K = 4 and K = 16, fluidbed value and standard error,
    count (bubbles after the size filter), error [%] = 100 (value - experiment) / experiment, and
    ``within`` (|error| <= 100 ``tolerance``).
    """
    rows = []
    for key, label, unit in TABLE3_QUANTITIES:
        ref = PAPER_TABLE3[key]
        value = None if bubbles is None else bubbles.get(key)
        error = None if value is None else 100.0 * (value - ref["experiment"]) / ref["experiment"]
        rows.append({
            "quantity": key, "label": label, "unit": unit, "experiment": ref["experiment"],
            "paper_K4": ref["K=4"], "paper_K16": ref["K=16"], "value": value,
            "stderr": None if bubbles is None else bubbles.get(f"{key}_se"),
            "count": None if bubbles is None else bubbles.get("count"),
            "error_percent": error, "within": error is not None and abs(error) <= 100.0 * tolerance,
        })
    return rows


def _real_umf(case: Case) -> float:
    """U_mf of the real particle (Wen-Yu) [m/s]."""
    p, g = case.particles, case.gas
    return float(umf_wen_yu(p.diameter, p.density, g.density, g.viscosity))


def cross_checks(case: Case, bubbles: dict | None, height: float = HEIGHT) -> dict:
    """Darton's D_b at ``height`` [m] for U0 and the real particle's U_mf (Wen-Yu), beside the measured D_b,
    and the consistency number f_b (pi D_b^2/4) / (U0 - U_mf) of ``analyze_run`` beside the experiment's."""
    u_mf = _real_umf(case)
    darton = float(bubble_diameter_darton(case.gas.u0, u_mf, height))
    b = bubbles or {}
    d = b.get("mean_diameter")
    return {
        "u0": case.gas.u0, "u_mf_wen_yu": u_mf, "height": height, "darton_diameter": darton,
        "mean_diameter": d, "diameter_over_darton": None if d is None else d / darton,
        "consistency_ratio": b.get("consistency_ratio"), "consistency_ratio_se": b.get("consistency_ratio_se"),
        "consistency_ratio_experiment": PAPER_TABLE3["consistency_ratio"]["experiment"],
    }


def pressure_check(case: Case, bed: dict | None, bed_weight: float) -> dict:
    """The mean pressure drop of ``analyze_run``'s ``bed`` [Pa] against the bed weight M g / A [Pa].

    The pressure drop is distributor minus outlet, so it holds the gas head rho_f,L g lz too; the ratio
    is given with and without it. The mean distributor load [Pa] (the weight the gas does not carry,
    :meth:`fluidbed.simulation.Simulation.distributor_load`) is given as a ratio too, when recorded.
    """
    head = scale(case).gas_density * G * case.domain.lz
    dp = None if bed is None else bed.get("mean_pressure_drop")
    load = None if bed is None else bed.get("mean_distributor_load")
    return {
        "mean_pressure_drop": dp, "std_pressure_drop": None if bed is None else bed.get("std_pressure_drop"),
        "bed_weight": bed_weight, "gas_head": head, "mean_distributor_load": load,
        "ratio": None if dp is None else dp / bed_weight,
        "ratio_without_head": None if dp is None else (dp - head) / bed_weight,
        "distributor_load_ratio": None if load is None else load / bed_weight,
    }


def _case_info(case: Case, run_summary: dict, overrides: Sequence[str]) -> dict:
    scaled = scale(case)
    rep = report(scaled)
    return {
        "name": case.name, "K": scaled.K, "method": scaled.method, "count_mode": scaled.count_mode,
        "particles": run_summary["particles"], "particles_estimate": rep["quantities"]["count"]["virtual"],
        "diameter_real": case.particles.diameter, "diameter": scaled.diameter,
        "particle_density": scaled.particle_density, "gas_density": scaled.gas_density,
        "gas_viscosity": scaled.gas_viscosity, "stiffness": case.contact.stiffness,
        "restitution": case.contact.restitution, "friction": case.contact.friction,
        "dt": run_summary["dt"], "contact_duration": scaled.contact_duration,
        "nx": case.gas.nx, "nz": case.gas.nz, "cell_over_d": case.domain.lx / case.gas.nx / scaled.diameter,
        "domain": [case.domain.lx, case.domain.ly, case.domain.lz], "static_bed_height": case.particles.bed_height,
        "u0": case.gas.u0, "overrides": list(overrides), "warnings": rep["warnings"],
    }


def _bubble_row(analysis: dict) -> dict:
    """The Table 3 numbers of one analysis at each threshold (``analyze_run``'s summary)."""
    bubbles = {f"{THRESHOLDS[0]:g}": analysis["bubbles"], **analysis["bubbles_other_thresholds"]}
    keys = ("count", "duration", "mean_diameter", "mean_diameter_se", "mean_rise_velocity",
            "mean_rise_velocity_se", "frequency", "frequency_se")
    return {thr: None if b is None else {k: b.get(k) for k in keys} for thr, b in bubbles.items()}


def sensitivity(case: Case, run_dir: str | Path, branches: Sequence[str | Path], out_dir: str | Path,
                height: float = HEIGHT, min_diameter: float = MIN_DIAMETER,
                settle: float = SENSITIVITY_SETTLE, velocity_window: int = VELOCITY_WINDOW) -> dict:
    """Bubble statistics of sensitivity runs: branches of the validation run (``fluidbed run --from RUN``).

    Each branch is analysed from ``settle`` [s] after its branch point to its end, and set beside the
    validation run over a window of the same length just before the branch point (when the validation
    run ends there (within 1 ms), as it does when the branches start from its
    final checkpoint). Returns
    {"settle", "reference" (None or {"t_start", "t_end", "bubbles"}), "branches": [{"run", "changes",
    "t_branch", "t_start", "t_end", "bubbles", "pressure_drop", "cost"}]}; the analyses go to
    ``out_dir/sensitivity/NAME`` (summary and crossings; no figures).
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    rows = []
    for branch in map(Path, branches):
        folder = RunFolder(branch)
        origin = folder.branch_origin()
        if origin is None:
            raise CaseError(f"--sensitivity {branch}: not a branch of a run (make one with "
                            f"fluidbed run --from {run_dir} -o {branch} --set ...)")
        source, t_branch, changes = origin
        if source.resolve() != run_dir.resolve():
            raise CaseError(f"--sensitivity {branch}: a branch of {source}, not of the validation run {run_dir}")
        with folder.lock():
            analysis = analyze_run(branch, threshold=THRESHOLDS[0], height=height, min_diameter=min_diameter,
                                   u_mf=_real_umf(case), out_dir=out_dir / "sensitivity" / branch.name,
                                   extra_thresholds=THRESHOLDS[1:], t_start=t_branch + settle, figures=False,
                                   movie=False, velocity_window=velocity_window)
        t_end = folder.summary(required=True)["time"]
        bed = analysis.get("bed") or {}
        rows.append({"run": str(branch), "changes": changes, "t_branch": t_branch, "t_start": t_branch + settle,
                     "t_end": t_end, "bubbles": _bubble_row(analysis),
                     "pressure_drop": bed.get("mean_pressure_drop"),
                     "cost": folder.cost()})
    reference = None
    run_end = RunFolder(run_dir).summary(required=True)["time"]
    longest = max((r["t_end"] - r["t_start"] for r in rows), default=0.0)
    if rows and longest > 0 and all(abs(r["t_branch"] - run_end) < 1e-3 for r in rows):
        analysis = analyze_run(run_dir, threshold=THRESHOLDS[0], height=height, min_diameter=min_diameter,
                               u_mf=_real_umf(case), out_dir=out_dir / "sensitivity" / "reference",
                               extra_thresholds=THRESHOLDS[1:], t_start=run_end - longest, figures=False,
                               movie=False, velocity_window=velocity_window)
        bed = analysis.get("bed") or {}
        reference = {"t_start": run_end - longest, "t_end": run_end, "bubbles": _bubble_row(analysis),
                     "pressure_drop": bed.get("mean_pressure_drop")}
    return {"settle": settle, "reference": reference, "branches": rows}


# ---------------------------------------------------------------------------- the whole validation
def validate_paper(case: Case, run_dir: str | Path, out_dir: str | Path, t_end: float | None = None,
                   t_start: float = T_START, analyze_only: bool = False, overrides: Sequence[str] = (),
                   command: str | None = None, progress: bool = True, height: float = HEIGHT,
                   min_diameter: float = MIN_DIAMETER, sensitivity_runs: Sequence[str | Path] = (),
                   velocity_window: int = VELOCITY_WINDOW) -> dict:
    """Run (or continue) ``case`` in ``run_dir`` to ``t_end`` [s], analyse it and write the report to ``out_dir``.

    ``t_start`` [s]: the start-up transient left out of the analysis; ``analyze_only``: no run, the
    folder is analysed as it is (it must hold the same case and no process may be working in it);
    ``overrides``: the ``--set`` settings, for the report; ``height`` [m] and ``min_diameter`` [m]: the
    bubble measuring height and size filter (the paper's by default); ``sensitivity_runs``: branches of the
    run (:func:`sensitivity`), reported beside it; ``velocity_window``: gas frames on each side of a crossing
    that a rise velocity is fitted over (1: the paper's single-step centroid method). Returns the results (as in
    results.json); when a signal stopped the run, only {"run": ...} with its ``stopped_by``, and no report.
    """
    if not (math.isfinite(t_start) and t_start >= 0.0):
        raise CaseError(f"--t-start = {t_start}: out of range (allowed: a number >= 0, in s)")
    if problem := velocity_window_problem(velocity_window, "--velocity-window"):
        raise CaseError(problem)
    if analyze_only and t_end is not None:
        raise CaseError("--t-end cannot be given with --analyze-only (nothing is run)")
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    folder = RunFolder(run_dir)
    started = _dt.datetime.now().astimezone()
    load_start, uptime_start = load_average(), uptime()
    if analyze_only:
        folder.check_case(case)
        run = {"action": "none (--analyze-only)", "finished": None, "stopped_by": None}
    else:
        run = ensure_run(case, run_dir, t_end, progress)
        if not run["finished"]:
            return {"run": run}
    if not (folder / folder.FRAMES).exists():
        raise FileNotFoundError(f"{run_dir}: no {folder.FRAMES} to analyse")
    run_summary = folder.summary(required=True)
    run["time"] = run_summary["time"]
    with folder.lock():  # no run may change frames.h5 under the analysis
        analysis = analyze_run(run_dir, threshold=THRESHOLDS[0], height=height, min_diameter=min_diameter,
                               u_mf=_real_umf(case), out_dir=out_dir / "analysis", extra_thresholds=THRESHOLDS[1:],
                               t_start=t_start, tracer_dt=TRACER_DT, movie=False, velocity_window=velocity_window)
    cost = folder.cost()
    bubbles = {f"{THRESHOLDS[0]:g}": analysis["bubbles"], **analysis["bubbles_other_thresholds"]}
    results = {
        "command": command or f"validate_paper(case {case.name}, {str(run_dir)!r}, {str(out_dir)!r})",
        "date": started.isoformat(timespec="seconds"),
        "machine": machine_info(),
        "load_average": {"start": load_start, "end": load_average()},
        "uptime": {"start": uptime_start, "end": uptime()},
        "run_dir": str(run_dir), "run": run,
        "t_end": None if analyze_only else case.time.t_end if t_end is None else t_end,
        "settings": {"t_start": t_start, "height": height, "min_diameter": min_diameter,
                     "velocity_window": velocity_window,
                     "thresholds": list(THRESHOLDS), "tolerance": TOLERANCE, "tracer_dt": TRACER_DT,
                     "dem_throughput": DEM_THROUGHPUT},
        "case": _case_info(case, run_summary, overrides),
        "cost": cost,
        "table2": table2(case, scale(case).K, cost["wall_per_simulated_s"]),
        "table3": {thr: table3(b) for thr, b in bubbles.items()},
        "bubbles": bubbles,
        "cross_checks": cross_checks(case, analysis["bubbles"], height),
        "pressure": pressure_check(case, analysis.get("bed"), run_summary["bed_weight_pressure_drop_Pa"]),
        "tracers": analysis.get("tracers"),
        "figures": [os.path.relpath(p, out_dir) for p in analysis["files"]["figures"]],
        "analysis_notes": analysis["notes"],
    }
    if sensitivity_runs:
        results["sensitivity"] = sensitivity(case, run_dir, sensitivity_runs, out_dir, height, min_diameter,
                                             velocity_window=velocity_window)
    write_report(results, out_dir)
    return results


