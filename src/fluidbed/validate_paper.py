"""Validation against the paper's pseudo-2-D bed (``fluidbed validate paper``).

The embedded case ``paper_pseudo2d`` (the paper's Table 1) at scale K is run into a run
folder -- resumably: a later call with a longer ``t_end`` continues the run from its checkpoint --
then analysed by :func:`fluidbed.analysis.report.analyze_run` (bubbles with eps >= 0.8 and 0.85
crossing 0.8 m with D_b >= 0.13 m, after a start-up transient) and reported next to the paper:

- Table 2: particle counts, time steps and cost at K = 1, 4, 8, 16, 32, with this run's measured
  wall time per simulated second (all legs of the run, from its ``legs.jsonl``);
- Table 3: mean bubble diameter, rise velocity and frequency against the experiment and the
  paper's K = 4 and K = 16, accepted when within 15 % of the experiment;
- Darton's bubble diameter and the consistency number f_b (pi D_b^2 / 4) / (U0 - U_mf);
- the mean pressure drop against the bed weight M g / A.

The report folder gets ``README.md``, ``results.json`` (SI units) and ``analysis/`` (the figures,
CSV files and summary of the analysis); a hand-written ``discussion.md`` there is appended to the
README. :func:`validate_paper` takes the case, so the tests run the whole pipeline on a tiny bed.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from pathlib import Path
from typing import Sequence

from .analysis.report import analyze_run, velocity_window_problem
from .case import Case, CaseError
from .correlations import G, bubble_diameter_darton, umf_wen_yu
from .io.run_folder import RunFolder
from .runner import ensure_run
from .similarity import DEM_THROUGHPUT, report, scale
from .machine import load_average, machine_info, uptime
from .validate import PAPER_COUNT, PAPER_KS, PAPER_LOADS, _frac

__all__ = [
    "validate_paper",
    "table2",
    "table3",
    "cross_checks",
    "pressure_check",
    "write_report",
    "CASE_NAME",
    "TOLERANCE",
    "T_START",
    "SENSITIVITY_SETTLE",
    "sensitivity",
    "THRESHOLDS",
    "PAPER_TABLE3",
    "paper_reference",
]

CASE_NAME = "paper_pseudo2d"
"""The embedded case of the paper's bed."""

TOLERANCE = 0.15
"""Acceptance: a Table 3 quantity within this fraction of the experiment."""

PAPER_TABLE3 = {
    "mean_diameter": {"experiment": 0.163, "K=4": 0.152, "K=16": 0.148},
    "mean_rise_velocity": {"experiment": 1.09, "K=4": 1.15, "K=16": 1.24},
    "frequency": {"experiment": 2.5, "K=4": 2.62, "K=16": 2.75},
    "consistency_ratio": {"experiment": 0.2},
}
"""The paper's Table 3: bubbles crossing 0.8 m with D_b >= 0.13 m, the experiment and its simulations at
K = 4 and 16 (and the experiment's consistency number f_b (pi D_b^2/4) / (U0 - U_mf))."""

T_START = 5.0
"""Default start-up transient left out of the analysis [s]."""

THRESHOLDS = (0.8, 0.85)
"""Void fractions of a bubble: the paper's and a second one to show the sensitivity."""

HEIGHT = 0.8
"""Measuring height of the paper's bubble statistics [m]."""

MIN_DIAMETER = 0.13
"""The paper's size filter on bubbles crossing the measuring height [m]."""

VELOCITY_WINDOW = 2
"""Gas frames on each side of a crossing that a bubble's rise velocity is fitted over (the analysis default;
1 is the paper's single-step centroid method)."""

TRACER_DT = 6.0
"""Flow pattern (paper Fig. 5): tracers marked at T0 and shown at T0 + this [s]."""

_TABLE3 = (
    ("mean_diameter", "mean bubble diameter", "m"),
    ("mean_rise_velocity", "mean rise velocity", "m/s"),
    ("frequency", "bubble frequency", "1/(s m)"),
)

SENSITIVITY_SETTLE = 2.0
"""A sensitivity run (a branch of the validation run) is analysed from this long after its branch point [s]."""

_FIGURES = {
    "void_fraction_series.png": "Fig. 4-like: void-fraction snapshots, 0.1 s apart (bubbles outlined)",
    "flow_pattern.png": f"Fig. 5-like flow pattern: particles at the top of the bed at T0 (black) and at "
                        f"T0 + {TRACER_DT:g} s",
    "pressure.png": "pressure drop (and bed height) series and the spectrum of the pressure drop",
    "void_fraction.png": "the last void-fraction frame with the particles",
    "bubble_crossings.png": "bubbles crossing the measuring height: diameter against time, with the size filter",
}


# ---------------------------------------------------------------------------- the run
# ---------------------------------------------------------------------------- the tables
def paper_reference(case_name: str | None, height: float, min_diameter: float) -> dict | None:
    """The paper's Table 3 for :func:`fluidbed.analysis.report.analyze_run`'s ``reference``: for the
    paper's case (``CASE_NAME``) analysed at the paper's height and size filter, else None."""
    if case_name != CASE_NAME or not (math.isclose(height, HEIGHT) and math.isclose(min_diameter, MIN_DIAMETER)):
        return None
    return {"columns": {"experiment": "exp.", "K=4": "paper K=4", "K=16": "paper K=16"}, "values": PAPER_TABLE3}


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
    for key, label, unit in _TABLE3:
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


# ---------------------------------------------------------------------------- the report
def _num(v, fmt: str = ".3g") -> str:
    return "—" if v is None else format(v, fmt)


def _table3_lines(rows: list[dict]) -> list[str]:
    lines = ["| quantity | experiment | paper K = 4 | paper K = 16 | fluidbed ± SE | error vs experiment | n "
             f"| within {100 * TOLERANCE:g} %? |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        value = _num(r["value"], ".4g") + ("" if r["stderr"] is None else f" ± {r['stderr']:.2g}")
        error = "—" if r["error_percent"] is None else f"{r['error_percent']:+.1f} %"
        lines.append(f"| {r['label']} [{r['unit']}] | {r['experiment']:g} | {r['paper_K4']:g} | {r['paper_K16']:g} "
                     f"| {value} | {error} | {_num(r['count'], 'd')} | {'yes' if r['within'] else 'no'} |")
    return lines


def _table2_lines(results: dict) -> list[str]:
    lines = ["| K | d [mm] | particles (height-mode estimate) | paper's nominal count | DEM dt [s] "
             "| estimated wall per simulated s | ideal load K^-4.5 | paper (measured load) "
             "| measured wall per simulated s | measured load (vs estimate at K = 1) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["table2"]:
        measured = r.get("measured_wall_per_simulated_s")
        if "error" in r:
            lines.append(f"| {r['K']:g} | {r['error']} |" + " — |" * 8)
            continue
        lines.append(f"| {r['K']:g} | {1e3 * r['diameter']:.3g} | {r['count']:,} | {r['count_nominal']:,} "
                     f"| {r['dt']:.3g} | {r['estimated_wall_per_simulated_s']:.3g} s | {_frac(r['ideal_load'])} "
                     f"| {_frac(r['paper_load']) if r['paper_load'] else '—'} "
                     f"| {'—' if measured is None else f'{measured:.3g} s'} "
                     f"| {_frac(r['measured_load']) if r['measured_load'] else '—'} |")
    return lines


def _sensitivity_lines(results: dict) -> list[str]:
    sens = results.get("sensitivity")
    if not sens:
        return []
    lines = ["## Sensitivity runs: branches of this run", "",
             f"Each branch continues this run from its checkpoint with the keys named changed (`fluidbed run --from "
             f"{results['run_dir']} -o BRANCH --set KEY=VALUE ...`) and is analysed from {sens['settle']:g} s after "
             "the branch point, so the statistics start from the same developed bed. Means ± SE, bubbles crossing "
             "the measuring height after the size filter:", ""]
    for thr in (f"{t:g}" for t in THRESHOLDS):
        lines += [f"ε ≥ {thr}:", "", "| run | changed | window [s] | n | D_b [m] | u_b [m/s] | f [1/(s m)] |",
                  "|---|---|---|---|---|---|---|"]
        rows = [("this run, whole window", "—", results["bubbles"].get(thr), results["settings"]["t_start"],
                 results["run"]["time"])]
        if sens["reference"]:
            ref = sens["reference"]
            rows.append(("this run, just before the branches", "—", ref["bubbles"].get(thr), ref["t_start"],
                         ref["t_end"]))
        rows += [(f"`{b['run']}`", b["changes"], b["bubbles"].get(thr), b["t_start"], b["t_end"])
                 for b in sens["branches"]]
        for name, changes, st, t0, t1 in rows:
            if not st or not st.get("count"):
                lines.append(f"| {name} | {changes} | {t0:.4g}–{t1:.4g} | 0 | — | — | — |")
                continue
            cells = [f"{_num(st[k], '.3g')} ± {_num(st[k + '_se'], '.2g')}"
                     for k in ("mean_diameter", "mean_rise_velocity", "frequency")]
            lines.append(f"| {name} | {changes} | {t0:.4g}–{t1:.4g} | {st['count']} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _readme(results: dict) -> str:
    m, c, cost, run = results["machine"], results["case"], results["cost"], results["run"]
    s, x, p = results["settings"], results["cross_checks"], results["pressure"]
    load = results["load_average"]
    primary = results["table3"][f"{THRESHOLDS[0]:g}"]
    verdict = ", ".join(f"{r['label']} {'yes' if r['within'] else 'no'}" for r in primary)
    lines = [
        f"# Validation: the paper's pseudo-2-D bed at K = {c['K']:g}",
        "",
        f"Made by `{results['command']}` on {results['date']}.",
        "",
        f"fluidbed {m['fluidbed']}, numpy {m['numpy']}, numba {m['numba']} ({m['numba_threads']} threads), "
        f"python {m['python']}; machine: {m['cpu']}, {m['cores']} cores; load average (1, 5, 15 min) "
        f"{load['start']} at the start of this call and {load['end']} at its end (`{results['uptime']['end']}`).",
        "",
        f"Run folder `{results['run_dir']}` (this call: {run['action']}), simulated to t = {run['time']:.4g} s; the "
        f"statistics leave out the first {s['t_start']:g} s. All numbers: `results.json` (SI units); the "
        "analysis (figures, CSV files, its own summary.json): `analysis/`.",
        "",
        f"**Acceptance (within {100 * TOLERANCE:g} % of the experiment, ε ≥ {THRESHOLDS[0]:g}): {verdict}.**",
        "",
        "## The case as run",
        "",
        f"- embedded case `{c['name']}`, similarity K = {c['K']:g} (method {c['method']}, count mode "
        f"{c['count_mode']}); overrides: {', '.join(f'`--set {o}`' for o in c['overrides']) or 'none'}",
        f"- particles filled: {_num(c['particles'], ',')} (estimate before filling: {c['particles_estimate']:,}), "
        f"d = {1e3 * c['diameter']:.4g} mm (real {1e3 * c['diameter_real']:.4g} mm), "
        f"ρp = {c['particle_density']:g} kg/m³; "
        f"box {' × '.join(f'{v:g}' for v in c['domain'])} m, static bed height {_num(c['static_bed_height'], 'g')} m",
        f"- gas: ρf = {c['gas_density']:.4g} kg/m³, μ = {c['gas_viscosity']:.4g} Pa s, U0 = {c['u0']:g} m/s; "
        f"grid {c['nx']} × {c['nz']} (cell width {c['cell_over_d']:.3g} d)",
        f"- contact: k = {c['stiffness']:g} N/m, e = {c['restitution']:g}, μf = {c['friction']:g}; "
        f"DEM dt = {c['dt']:.4g} s (t_c = {c['contact_duration']:.4g} s)",
        "- warnings of `fluidbed scale`: " + ("; ".join(c["warnings"]) or "none"),
        "",
        f"## Table 3: bubbles crossing {s['height']:g} m with D_b ≥ {s['min_diameter']:g} m",
        "",
    ]
    for thr, rows in results["table3"].items():
        b = results["bubbles"].get(thr)
        span = "no statistics" if b is None else (
            f"{b['count']} of {b['n_crossings_all']} crossings pass the size filter in {b['duration']:.4g} s "
            f"over a width of {b['bed_width']:g} m")
        lines += [f"ε ≥ {thr} ({span}):", "", *_table3_lines(rows), ""]
    window = s.get("velocity_window", VELOCITY_WINDOW)
    lines += [
        "Standard errors: s/√n for the means, √n/(T W) for the frequency (Poisson). Rise velocity: "
        + ("the centroid's displacement over the one frame step of the crossing (the paper's method, "
           "`--velocity-window 1`)." if window == 1 else
           f"the slope of the centroid's height over {window} gas frames on each side of the crossing "
           f"(`--velocity-window {window}`; 1 is the paper's single-step method)."),
        "",
        "## Cross-checks",
        "",
        f"- Darton et al. (1977) at h = {x['height']:g} m, U0 = {x['u0']:g} m/s, U_mf (Wen–Yu, real particle) = "
        f"{x['u_mf_wen_yu']:.4g} m/s: D_b = {x['darton_diameter']:.3g} m (a 3-D correlation); fluidbed "
        f"{_num(x['mean_diameter'])} m (ratio {_num(x['diameter_over_darton'])}).",
        f"- consistency f_b (π D_b²/4) / (U0 − U_mf) = {_num(x['consistency_ratio'])}"
        f"{'' if x['consistency_ratio_se'] is None else ' ± ' + format(x['consistency_ratio_se'], '.2g')} "
        f"(experiment ≈ {x['consistency_ratio_experiment']:g}).",
        f"- mean pressure drop (distributor − outlet) {_num(p['mean_pressure_drop'], '.5g')} Pa "
        f"(std {_num(p['std_pressure_drop'])} Pa) against the bed weight M g / A = {p['bed_weight']:.5g} Pa: "
        f"ratio {_num(p['ratio'], '.4f')}; without the gas head ρf g lz = {p['gas_head']:.4g} Pa: "
        f"{_num(p['ratio_without_head'], '.4f')}"
        + ("" if p.get("distributor_load_ratio") is None else
           f"; the distributor carries {_num(p['distributor_load_ratio'], '.4f')} of the weight (mean contact load "
           f"{_num(p['mean_distributor_load'], '.4g')} Pa, over the part of the run that recorded it)") + ".",
        "",
        *_sensitivity_lines(results),
        "## Table 2 of fluidbed: particles and cost against K",
        "",
        *_table2_lines(results),
        "",
        f"Estimates: N / dt / {s['dem_throughput']:.3g} particle-steps per second (`fluidbed scale`). Measured: the "
        f"wall time of all {len(cost['legs'])} leg(s) of the run in `legs.jsonl`, {cost['wall_s']:.4g} s, over the "
        f"{cost['simulated_s']:.4g} s of simulated time they covered (making the bed, {cost['bed_wall_s']:.3g} s, "
        "not included"
        + (f"; {cost['open_legs']} leg(s) with no end recorded left out" if cost["open_legs"] else "")
        + "). The machine is shared with other work and the legs may have run at other loads than the ones noted "
        "above; the paper's loads are relative to its K = 1 run, the measured load here to the estimate at K = 1.",
        "",
        "## Figures",
        "",
    ]
    tr = results.get("tracers")
    for f in results["figures"]:
        caption = _FIGURES.get(Path(f).name, Path(f).name)
        if Path(f).name == "flow_pattern.png" and tr:
            caption += f" (T0 = {tr['t0']:.4g} s, shown at {tr['t1']:.4g} s)"
        lines += [f"- {caption}: [{f}]({f})"]
    if results["analysis_notes"]:
        lines += ["", "Notes of the analysis:", "", *(f"- {n}" for n in results["analysis_notes"])]
    lines.append("")
    if results.get("discussion"):
        lines += ["## Discussion", "", results["discussion"].strip(), ""]
    return "\n".join(lines)


def write_report(results: dict, out_dir: str | Path) -> None:
    """Write ``README.md`` and ``results.json`` of ``results`` into ``out_dir``; a ``discussion.md`` there
    (hand-written notes, kept across regenerations) is appended to the README."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if (out_dir / "discussion.md").exists():
        results["discussion"] = (out_dir / "discussion.md").read_text(encoding="utf-8")
    (out_dir / "README.md").write_text(_readme(results), encoding="utf-8")
    (out_dir / "results.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
