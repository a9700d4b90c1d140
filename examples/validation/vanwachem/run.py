"""The pseudo-2-D bed of van Wachem et al. (2001), Lethe's CFD-DEM validation example (issue #22).

Runs ``vanwachem.toml`` (next to this file) into a run folder -- resumably: the same command
continues a run that a signal stopped, a longer ``--t-end`` continues a finished one -- and reports,
from ``--t-start`` on, against the experiment:

- the gas pressure at 45 mm above the distributor, averaged over x in [0.042, 0.048] m (the
  experiment's transducer): its fluctuation, its std and its Welch spectrum with the dominant frequency;
- the bed height (the run's /bed series: 99 % of the particle tops lie below it) and its spectrum;
- the mean pressure drop (distributor minus outlet, less the gas head) against the net bed weight;
- other runs (``--sensitivity RUN``): branches of this run (``fluidbed run --from RUN -o BRANCH --set
  KEY=VALUE``, analysed from ``SETTLE`` s after their branch point) or fresh runs of a changed case
  (``fluidbed run vanwachem.toml -o RUN --set KEY=VALUE``), with the same numbers, in one table.

    NUMBA_NUM_THREADS=1 python examples/validation/vanwachem/run.py --runs RUN [--t-end S] [--t-start S]
        [-o DIR] [--analyze-only] [--sensitivity RUN ...] [--set TABLE.KEY=VALUE ...] [-q]
    python examples/validation/vanwachem/run.py --summary [-o DIR]

``--summary`` runs nothing: it sets every report below the report folder (their results.json) in one table,
``sensitivity.md``, each row's changes given against the recommended settings (the ``recommended/`` report).

The report (``README.md``, ``results.json`` in SI units, PNG figures) goes to docs/validation/vanwachem/
by default; a hand-written ``discussion.md`` there is appended to the README. Uses fluidbed's public API only.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import shlex
import sys
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fluidbed.analysis import load_run, probe_series, run_bed_signals, running_frequency, signal_spectrum
from fluidbed.analysis.data import case_value
from fluidbed.analysis.figures import plot_pressure_spectrum, plot_void_fraction_series
from fluidbed.case import CaseError, apply_setting, case_differences, case_from_dict, editable, load_case
from fluidbed.correlations import G
from fluidbed.dem.system import WALL_NAMES
from fluidbed.machine import load_average, machine_info
from fluidbed.studies.formatting import write_report_folder
from fluidbed.io.run_folder import RunFolder, RunFolderError
from fluidbed.runner import ensure_run
from fluidbed.similarity import scale

HERE = Path(__file__).resolve().parent
CASE_FILE = HERE / "vanwachem.toml"
REPORT = HERE.parents[2] / "docs" / "validation" / "vanwachem"

PROBE_HEIGHT = 0.045
"""Height of the experiment's pressure transducer above the distributor [m]."""

PROBE_X = (0.042, 0.048)
"""The x range the probe is averaged over [m] (the bed is 0.09 m wide)."""

T_START = 1.5
"""Start-up left out of the statistics [s] (as in issue #22)."""

SEGMENT = 2.0
"""Welch segment [s]: bins of 0.5 Hz, about 7 half-overlapping segments over 8.5 s."""

RUNNING_WINDOW = 5.0
"""Window of the running dominant frequency [s] (Welch segments of ``SEGMENT``), slid by ``RUNNING_STEP``: long
enough for two segments, short enough to show a start-up that a whole-record spectrum averages away."""

RUNNING_STEP = 1.0
"""Step of the running dominant frequency's windows [s]."""

SETTLE = 1.0
"""A branch is analysed from this long after its branch point [s]."""

FULL_T_END = 10.0
"""The length of the run the experiment is compared with [s]."""

EXPERIMENT = {
    "pressure_frequency": {"value": "2.0–2.4 (PSD peak 2.4)", "target": (1.7, 2.7)},
    "pressure_std": {"value": "≈ 92", "target": None},
    "mean_bed_height": {"value": "0.125 (0.094–0.149)", "target": (0.105, 0.145)},
    "bed_height_frequency": {"value": "≈ 2.5–3", "target": None},
    "pressure_drop_ratio": {"value": "—", "target": (0.95, 1.05)},
}
"""Van Wachem et al.'s numbers as digitised by Lethe and quoted in issue #22, and the issue's targets
(the "done when" ranges: 2.2 ± 0.5 Hz, 0.125 ± 0.02 m, ΔP within 5 % of the weight)."""

ISSUE_RUN = {"pressure_frequency": "5.2", "pressure_std": "38", "mean_bed_height": "0.110",
             "bed_height_frequency": "4.4–5.2", "pressure_drop_ratio": "1.02"}
"""fluidbed's numbers as first reported in issue #22 (a 10 s run made outside this study, t = 1.5–10 s)."""

ROWS = (
    ("pressure_frequency", "dominant frequency of the pressure at 45 mm [Hz]", ".3g"),
    ("pressure_std", "std of the pressure at 45 mm [Pa]", ".3g"),
    ("mean_bed_height", "mean bed height [m]", ".3f"),
    ("bed_height_frequency", "dominant frequency of the bed height [Hz]", ".3g"),
    ("pressure_drop_ratio", "mean ΔP (less the gas head) / net bed weight", ".3f"),
)


# ------------------------------------------------------------------------------------- the numbers
def analyse(run_dir: Path, t_start: float) -> dict:
    """The pressure probe, the bed height and the pressure drop of ``run_dir`` from ``t_start`` [s] on,
    with the series the figures need under ``_series`` (left out of results.json)."""
    run = load_run(run_dir, particles=False)
    if not run.has_gas or run.bed_time is None:
        raise SystemExit(f"{run_dir}: no gas frames or bed series to analyse")
    used = run.gas_time >= t_start
    if used.sum() < 2:
        raise SystemExit(f"{run_dir}: the run reaches t = {run.gas_time[-1]:.4g} s, not past --t-start {t_start:g} s")
    t, p = run.gas_time[used], probe_series(run.p[used], run.x_c, run.z_c, PROBE_HEIGHT, PROBE_X)
    eps = probe_series(run.eps[used], run.x_c, run.z_c, PROBE_HEIGHT, PROBE_X)
    p_spec = signal_spectrum(t, p, segment=SEGMENT)
    bed = run.bed_time >= t_start
    tb, h = run.bed_time[bed], run.bed_height[bed]
    h_spec = signal_spectrum(tb, h, segment=SEGMENT)
    signals = run_bed_signals(run, t_start)
    rho_f = run.scaled["gas_density"]
    head = rho_f * G * run.lz
    net = signals.weight * (1.0 - rho_f / run.case["particles"]["density"])
    dp = signals.mean_pressure_drop
    tops = highest_tops(run_dir, run.particle_time, t_start)
    return {
        "t_start": t_start, "t_end": float(max(run.gas_time[-1], run.bed_time[-1])), "window": float(t[-1] - t[0]),
        "pressure_frequency": p_spec.dominant_frequency, "pressure_mean": float(p.mean()),
        "pressure_std": float(p.std()), "pressure_spectrum": p_spec.to_dict(),
        "void_fraction_mean": float(eps.mean()), "void_fraction_std": float(eps.std()),
        "mean_bed_height": float(h.mean()), "bed_height_min": float(h.min()), "bed_height_max": float(h.max()),
        "bed_height_std": float(h.std()), "bed_height_frequency": h_spec.dominant_frequency,
        "bed_height_spectrum": h_spec.to_dict(),
        "mean_pressure_drop": dp, "std_pressure_drop": signals.std_pressure_drop, "bed_weight": signals.weight,
        "net_bed_weight": net, "gas_head": head, "pressure_drop_ratio": (dp - head) / net,
        "distributor_load_ratio": None if signals.mean_distributor_load is None
        else signals.mean_distributor_load / net,
        "highest_top_mean": None if tops is None else float(tops.mean()),
        "highest_top_std": None if tops is None else float(tops.std()),
        "highest_top_frames": 0 if tops is None else int(tops.size),
        "notes": run.notes,
        "_series": {"run": run, "t": t, "p": p, "p_spec": p_spec, "tb": tb, "h": h, "h_spec": h_spec,
                    "signals": signals},
    }


def highest_tops(run_dir: Path, particle_time, t_start: float) -> np.ndarray | None:
    """The top of the highest particle, z + d/2 [m], in each particle frame from ``t_start`` on: the bed height
    as Lethe's example measures it and compares with the experiment's; None without particle frames there."""
    if particle_time is None or not np.any(particle_time >= t_start):
        return None
    frames = np.flatnonzero(particle_time >= t_start)
    run = load_run(run_dir, gas=False, particle_frames=frames, velocities=False)
    return (run.pos[:, :, 2] + 0.5 * run.diameter[None, :]).max(axis=1)


def other_run(case, path: Path, t_start: float) -> dict:
    """A row of the sensitivity table: a branch of the study's run from SETTLE s after its branch point,
    or a fresh run of a changed case from ``t_start``, with what differs from the study's case."""
    folder = RunFolder(path)
    origin = folder.branch_origin()
    if origin is None:
        changes = "; ".join(f"{k} = {b!r}" for k, a, b in folder.differences(case))
        kind, start = "fresh run", t_start
    else:
        source, t_branch, changes = origin
        kind, start = f"branch of {source} at t = {t_branch:.4g} s", t_branch + SETTLE
    row = analyse(path, start)
    row.pop("_series")
    cost = run_cost(path)
    return {"run": str(path), "kind": kind, "changes": changes or "none", **row,
            "wall_per_simulated_s": None if cost is None else cost["wall_per_simulated_s"]}


def run_cost(run_dir: Path) -> dict | None:
    """The run's cost records (RunFolder.cost), or None for a run folder begun before fluidbed kept them
    (its log.txt is for reading only): the report then says the cost was not recorded."""
    try:
        return RunFolder(run_dir).cost()
    except RunFolderError:
        return None


def same_window(run_dir: Path, analysis: dict, rows: list[dict], cost: dict | None) -> list[dict]:
    """This study's run over each window of its branches that ends where the run ends (the branches went
    on beside it from one of its checkpoints): the same developed bed, over the same time, without the
    change."""
    starts = sorted({b["t_start"] for b in rows
                     if b["kind"].startswith("branch") and abs(b["t_end"] - analysis["t_end"]) < 1e-3})
    out = []
    for start in starts:
        row = analyse(run_dir, start)
        row.pop("_series")
        out.append({"run": str(run_dir), "kind": "this run", "changes": "— (this study's run, the branches' window)",
                    **row, "wall_per_simulated_s": None if cost is None else cost["wall_per_simulated_s"]})
    return out


# ------------------------------------------------------------------------------------- the figures
def _figure(rows: int) -> tuple[Figure, list]:
    fig = Figure(figsize=(8.0, 2.6 * rows + 0.4), dpi=100, layout="constrained")
    return fig, list(fig.subplots(rows, 1, squeeze=False)[:, 0])


def _series_figure(t, y, spec, label: str, unit: str, path: Path, mean_removed: bool,
                   band: tuple[float, float, str]) -> None:
    """y(t) over the window and its Welch PSD with the dominant frequency and the experiment's ``band``
    (f_lo [Hz], f_hi [Hz], label) marked."""
    fig, (a, b) = _figure(2)
    a.plot(t, y - y.mean() if mean_removed else y, lw=0.7)
    a.set_xlabel("t [s]")
    a.set_ylabel(f"{label}{' − mean' if mean_removed else ''} [{unit}]")
    a.set_title(f"{label}: std {y.std():.3g} {unit} over t = {t[0]:.3g}–{t[-1]:.3g} s", fontsize=10)
    if spec.f is None:
        b.set_xticks([])
        b.set_yticks([])
        b.text(0.5, 0.5, textwrap.fill(f"no spectrum: {spec.note}", 70), ha="center", va="center", fontsize=9,
               transform=b.transAxes)
    else:
        b.semilogy(spec.f[1:], spec.psd[1:], marker=".", lw=1.0)
        b.set_ylim(spec.psd[1:].max() * 1e-4, spec.psd[1:].max() * 3.0)
        b.axvline(spec.dominant_frequency, color="tab:red", ls="--", lw=0.8,
                  label=f"dominant {spec.dominant_frequency:.2f} Hz")
        b.axvspan(band[0], band[1], color="0.9", label=band[2])
        b.set_xlim(0.0, 15.0)
        b.legend(fontsize=8)
    b.set_xlabel("frequency [Hz]")
    b.set_ylabel(f"PSD [{unit}²/Hz]")
    b.set_title("Welch spectrum" + ("" if spec.resolution is None else
                                    f", segments of {1 / spec.resolution:.3g} s (bins {spec.resolution:.2g} Hz)"),
                fontsize=10)
    fig.savefig(path)


def running_frequencies(run, t_start: float) -> dict:
    """The dominant frequencies of the pressure at 45 mm and of the bed height in windows of ``RUNNING_WINDOW``
    every ``RUNNING_STEP`` (both shrunk in proportion where the record after ``T_START`` is shorter than two
    windows), from ``T_START`` (or an earlier ``t_start``) on: {"window", "segment", "step" [s], "t_start",
    "pressure": (mid times [s], frequencies [Hz]), "bed_height": (the same)}."""
    gas = run.gas_time >= min(T_START, t_start)
    t, p = run.gas_time[gas], probe_series(run.p[gas], run.x_c, run.z_c, PROBE_HEIGHT, PROBE_X)
    bed = run.bed_time >= min(T_START, t_start)
    window = min(RUNNING_WINDOW, 0.5 * float(t[-1] - t[0]))
    segment, step = min(SEGMENT, 0.5 * window), RUNNING_STEP * window / RUNNING_WINDOW
    return {"window": window, "segment": segment, "step": step, "t_start": t_start,
            "pressure": running_frequency(t, p, window, step, segment),
            "bed_height": running_frequency(run.bed_time[bed], run.bed_height[bed], window, step, segment)}


def _running_figure(running: dict, whole: dict, path: Path) -> None:
    """The running dominant frequencies against time, the whole window's beside them, the target band."""
    fig, (a,) = _figure(1)
    lo, hi = EXPERIMENT["pressure_frequency"]["target"]
    a.axhspan(lo, hi, color="0.9", label="#22's target for the pressure, 2.2 ± 0.5 Hz")
    for key, label, colour in (("pressure", "pressure at 45 mm", "tab:blue"), ("bed_height", "bed height", "tab:green")):
        mid, f = running[key]
        a.plot(mid, f, marker=".", color=colour, lw=1.0, label=f"{label}, windows of {running['window']:.3g} s")
        if whole[key] is not None:
            a.axhline(whole[key], color=colour, ls="--", lw=0.8,
                      label=f"{label} over the statistics' window: {whole[key]:.2f} Hz")
    a.axvline(running["t_start"], color="0.4", ls=":", lw=0.8, label=f"statistics from t = {running['t_start']:g} s")
    a.set_xlabel("mid time of the window [s]")
    a.set_ylabel("dominant frequency [Hz]")
    a.set_ylim(0.0, 8.0)
    a.set_title(f"dominant frequency in windows of {running['window']:.3g} s (Welch segments of "
                f"{running['segment']:.3g} s), every {running['step']:.3g} s",
                fontsize=10)
    a.legend(fontsize=7, loc="upper right")
    fig.savefig(path)


def figures(series: dict, out_dir: Path) -> list[str]:
    """The report's PNGs; returns their names."""
    s = series
    _series_figure(s["t"], s["p"], s["p_spec"], "pressure at 45 mm", "Pa", out_dir / "pressure_45mm.png", True,
                   (*EXPERIMENT["pressure_frequency"]["target"], "#22's target, 2.2 ± 0.5 Hz"))
    _series_figure(s["tb"], s["h"], s["h_spec"], "bed height", "m", out_dir / "bed_height.png", False,
                   (2.5, 3.0, "experiment, ≈ 2.5–3 Hz"))
    plot_pressure_spectrum(s["signals"], out_dir / "pressure_drop.png")
    _running_figure(s["running"], {"pressure": s["p_spec"].dominant_frequency,
                                   "bed_height": s["h_spec"].dominant_frequency}, out_dir / "frequency_in_time.png")
    run = s["run"]
    frames = np.arange(run.gas_time.size)[-1:-31:-5][::-1]  # the last 0.3 s, every 0.05 s
    plot_void_fraction_series(run.eps[frames], run.gas_time[frames], run.x_c, run.z_c,
                              out_dir / "void_fraction_series.png")
    return ["pressure_45mm.png", "bed_height.png", "pressure_drop.png", "frequency_in_time.png",
            "void_fraction_series.png"]


# ------------------------------------------------------------------------------------- the report
def _num(v, fmt: str) -> str:
    return "—" if v is None else format(v, fmt)


def _within(key: str, value) -> str:
    target = EXPERIMENT[key]["target"]
    if target is None or value is None:
        return "—"
    return "yes" if target[0] <= value <= target[1] else "no"


def _cost_line(r: dict, m: dict) -> str:
    cost = r["cost"]
    if cost is None:
        return ("Cost: not recorded (the run folder was begun before fluidbed kept cost records; its log.txt "
                "gives the wall time of each leg).")
    return (f"Cost: {_num(cost['wall_per_simulated_s'], '.4g')} s of wall time per simulated second over "
            f"{len(cost['legs'])} leg(s) ({cost['wall_s']:.4g} s for {cost['simulated_s']:.4g} s; making the "
            f"bed, {cost['bed_wall_s']:.3g} s, not included; the threads are those of the commands that ran the "
            f"legs) on {m['cpu']} ({m['cores']} cores, shared with other work: load average {r['load_average']} at "
            f"the end of this call, which had {m['numba_threads']} numba thread(s)).")


def readme(r: dict) -> str:
    a, c, m = r["analysis"], r["case"], r["machine"]
    short = a["t_end"] < FULL_T_END - 1e-6
    lines = [
        "# Validation: the pseudo-2-D bed of van Wachem et al. (2001)",
        "",
        f"Made by `{r['command']}` on {r['date']} (run folder `{r['run_dir']}`, this call: {r['run']['action']}).",
        "",
    ]
    if short:
        lines += [f"**A short run: simulated to t = {a['t_end']:.4g} s, statistics over t = {a['t_start']:g}–"
                  f"{a['t_end']:.4g} s ({a['window']:.3g} s). The comparison of issue #22 is over t = {T_START:g}–"
                  f"{FULL_T_END:g} s; these numbers are a first look, not that result.** The same command without "
                  f"`--t-end` and `--t-start` continues the run to {FULL_T_END:g} s and reports it.", ""]
    else:
        lines += [f"Simulated to t = {a['t_end']:.4g} s; statistics over t = {a['t_start']:g}–{a['t_end']:.4g} s.", ""]
    lines += [
        "## Against the experiment",
        "",
        "| quantity | experiment | target (#22) | fluidbed, this run | within? | fluidbed as first reported in #22 |",
        "|---|---|---|---|---|---|",
    ]
    for key, label, fmt in ROWS:
        e = EXPERIMENT[key]
        target = "—" if e["target"] is None else f"{e['target'][0]:g}–{e['target'][1]:g}"
        value = _num(a[key], fmt)
        if key == "mean_bed_height":
            value += f" ({a['bed_height_min']:.3f}–{a['bed_height_max']:.3f})"
        lines.append(f"| {label} | {e['value']} | {target} | {value} | {_within(key, a[key])} | {ISSUE_RUN[key]} |")
    ps, hs = a["pressure_spectrum"], a["bed_height_spectrum"]
    lines += [
        "",
        f"- Pressure at 45 mm: the gas pressure (relative to the outlet) averaged over x = {PROBE_X[0]:g}–"
        f"{PROBE_X[1]:g} m at z = {PROBE_HEIGHT:g} m, from the gas frames every {c['frame_interval']:g} s; mean "
        f"{a['pressure_mean']:.4g} Pa. Welch spectrum: {SEGMENT:g} s segments, bins {_num(ps['frequency_resolution'], '.2g')} Hz"
        + (f"; {ps['note']}" if ps["note"] else "") + ". The void fraction at the probe: mean "
        f"{a['void_fraction_mean']:.3f}, std {a['void_fraction_std']:.3f}.",
        _running_line(a),
        f"- Bed height: below it lie 99 % of the particle tops, sampled every gas step; std {a['bed_height_std']:.3g} m"
        + (f"; {hs['note']}" if hs["note"] else "") + ".",
        _highest_line(a),
        f"- Pressure drop (distributor minus outlet): mean {a['mean_pressure_drop']:.4g} Pa (std "
        f"{a['std_pressure_drop']:.3g} Pa); less the gas head ρf g lz = {a['gas_head']:.3g} Pa, against the net bed "
        f"weight M g (1 − ρf/ρp) / A = {a['net_bed_weight']:.4g} Pa (gross {a['bed_weight']:.4g} Pa): ratio "
        f"{a['pressure_drop_ratio']:.4f}"
        + ("" if a["distributor_load_ratio"] is None else
           f"; the distributor carries {a['distributor_load_ratio']:.4f} of the net weight") + ".",
        "",
        "## The case as run",
        "",
        "[`examples/validation/vanwachem/vanwachem.toml`](../../../examples/validation/vanwachem/vanwachem.toml)"
        + "".join(f", **{key} = {value}**" for key, value in c.get("changed", [])) + ": "
        f"{c['particles']:,} spheres, d = {1e3 * c['diameter']:.4g} mm, ρp = {c['particle_density']:g} kg/m³, in a "
        f"{' × '.join(f'{v:g}' for v in c['domain'])} m box; {_contact_law(c)}, e = "
        f"{c['restitution']:g}, μ = {c['friction']:g} ({_walls(c)}); gas ρf = {c['gas_density']:g} kg/m³, "
        f"μ = {c['gas_viscosity']:.3g} Pa s, U0 = {c['u0']:g} m/s {_inflow(c)}, {c['drag']} drag, grid {c['nx']} × {c['nz']} "
        f"(cells {c['cell_over_d']:.3g} d), side walls {c['side_walls']}, "
        + ("the gas's friction on the front/back walls (Hele-Shaw, 12 μ u / ly²)" if c.get("wall_friction") else
           "no gas friction on the front/back walls (no Hele-Shaw term)")
        + f"; DEM dt = {c['dt']:.4g} s.",
        "",
        _cost_line(r, m),
        "",
    ]
    if r["sensitivity"]:
        lines += ["## Sensitivity: one change at a time", "",
                  f"Branches are analysed from {SETTLE:g} s after their branch point, fresh runs from "
                  f"{r['settings']['t_start']:g} s; branches that went on beside this run to its end are set beside "
                  "this run over the same window.", "",
                  "| run | changes | window [s] | f(p 45 mm) [Hz] | std p [Pa] | mean H [m] | f(H) [Hz] | ΔP / weight "
                  "| wall s / simulated s |", "|---|---|---|---|---|---|---|---|---|"]
        own = None if r["cost"] is None else r["cost"]["wall_per_simulated_s"]
        for b in [{"run": r["run_dir"], "changes": "— (this study's run)", "wall_per_simulated_s": own, **a},
                  *r["same_window"], *r["sensitivity"]]:
            lines.append(
                f"| `{b['run']}` | {b['changes']} | {b['t_start']:.4g}–{b['t_end']:.4g} "
                f"| {_num(b['pressure_frequency'], '.3g')} | {b['pressure_std']:.3g} | {b['mean_bed_height']:.3f} "
                f"| {_num(b['bed_height_frequency'], '.3g')} | {b['pressure_drop_ratio']:.3f} "
                f"| {_num(b['wall_per_simulated_s'], '.4g')} |")
        lines.append("")
    lines += ["## Figures", ""] + [f"- [{f}]({f})" for f in r["figures"]]
    if a["notes"]:
        lines += ["", "Notes:", "", *(f"- {n}" for n in a["notes"])]
    lines.append("")
    if r.get("discussion"):
        lines += [r["discussion"].strip(), ""]
    return "\n".join(lines)


def _highest_line(a: dict) -> str:
    """The highest particle's top, the bed height of Lethe's example (which it compares with the experiment's)."""
    if a.get("highest_top_mean") is None:
        return "- The highest particle: no particle frames in the statistics' window."
    return (f"- The top of the highest particle (the bed height as Lethe's example measures it and compares with the "
            f"experiment's 0.125 m), from the {a['highest_top_frames']} particle frames of the window: mean "
            f"{a['highest_top_mean']:.3f} m, std {a['highest_top_std']:.3g} m.")


def _windows_inside(a: dict) -> list[float]:
    """The pressure's dominant frequencies of the windows of ``running_frequency`` that lie in the statistics'
    window (those with a spectrum)."""
    r = a["running_frequency"]
    return [f for t, f in zip(r["pressure"]["t_mid"], r["pressure"]["f"])
            if f is not None and t - 0.5 * r["window"] >= a["t_start"] - 1e-9]


def _running_line(a: dict) -> str:
    """The spread of the pressure's dominant frequency over the windows of ``running_frequency`` that lie in the
    statistics' window (frequency_in_time.png)."""
    r = a["running_frequency"]
    inside = _windows_inside(a)
    if not inside:
        return f"- Running frequency (windows of {r['window']:.3g} s): no window inside the statistics' window has a spectrum."
    return (f"- The pressure's dominant frequency in windows of {r['window']:.3g} s (every {r['step']:.3g} s, "
            f"Welch segments of {r['segment']:.3g} s) inside the statistics' window: median {np.median(inside):.3g} Hz, "
            f"{min(inside):.3g}–{max(inside):.3g} Hz over {len(inside)} windows (frequency_in_time.png).")


def _contact_law(c: dict) -> str:
    """The normal contact law and its stiffness as run."""
    if c["contact_model"] == "hertz_mindlin":
        return f"Hertz–Mindlin E = {c['young_modulus']:g} Pa, ν = {c['poisson_ratio']:g}"
    return f"linear spring k = {c['stiffness']:g} N/m"


def _inflow(c: dict) -> str:
    """How the gas enters: fixed on every cell, or through a plate from a plenum."""
    drop = c.get("distributor_pressure_drop")
    return "uniform" if drop is None else f"through a {drop:g} Pa plate from a plenum"


def _walls(c: dict) -> str:
    """The particles' walls against the particles' own contact: 'walls the same', or which walls differ and how."""
    own = (c["restitution"], c["friction"])
    groups: dict[tuple, list[str]] = {}
    for name, wall in zip(WALL_NAMES, c.get("walls", [own] * 6)):
        if tuple(wall) != own:
            groups.setdefault(tuple(wall), []).append(name)
    if not groups:
        return "walls the same"
    return "walls the same but " + "; ".join(f"{' and '.join(n)}: e = {e:g}, μ = {mu:g}"
                                              for (e, mu), n in groups.items())


def _case_info(case) -> dict:
    p, g = case.particles, case.gas
    return {"particles": p.count, "diameter": p.diameter, "particle_density": p.density,
            "domain": [case.domain.lx, case.domain.ly, case.domain.lz], "stiffness": case.contact.stiffness,
            "contact_model": case.contact.model, "young_modulus": case.contact.young_modulus,
            "poisson_ratio": case.contact.poisson_ratio,
            "restitution": case.contact.restitution, "friction": case.contact.friction,
            "walls": case.walls.resolved(), "gas_density": g.density,
            "gas_viscosity": g.viscosity, "u0": g.u0, "distributor_pressure_drop": g.distributor_pressure_drop,
            "drag": g.drag, "nx": g.nx, "nz": g.nz,
            "cell_over_d": case.domain.lx / g.nx / p.diameter, "side_walls": g.side_walls,
            "wall_friction": g.wall_friction, "dt": scale(case).dt,
            "frame_interval": case.time.frame_interval,
            "changed": _changes(case)}


def _changes(case) -> list:
    """[dotted key, value] of every key where ``case`` differs from the case file."""
    return [[key, value] for key, value, _ in case_differences(case, load_case(CASE_FILE))]


def case_with(settings: list[str]):
    """The case file with the ``TABLE.KEY=VALUE`` settings applied (as fluidbed run --set); raises CaseError."""
    case = load_case(CASE_FILE)
    if not settings:
        return case
    data = editable(json.loads(case.model_dump_json()))
    for setting in settings:
        apply_setting(data, setting)
    return case_from_dict(data)


# ------------------------------------------------------------------------------------- one table of all reports
RECOMMENDED = "recommended"
"""The report folder (below the report root) of fluidbed's recommended settings for this bed: the summary's
reference row."""


def _from_recommended(changed: list, reference: dict, case_dump: dict) -> str:
    """What a report's case changes against the recommended one (both given as their changes to the case file)."""
    own = dict(changed)
    out = []
    for key in sorted(set(own) | set(reference)):
        if own.get(key) == reference.get(key):
            continue
        value = own[key] if key in own else case_value(case_dump, key)
        out.append(f"{key} = {_setting(value)}" + ("" if key in own else " (the case file's)"))
    return "; ".join(out) or "— (the recommended settings)"


def _setting(value) -> str:
    """A case value as the table writes it: numbers by %g, strings quoted, None as unset."""
    if value is None:
        return "unset"
    return f"{value:g}" if isinstance(value, float) else repr(value)


def _changed(r: dict) -> list:
    """A report's changes to the case file: as recorded, or, in a report made before they were, the ``--set``
    values of its command (the study checks that the run folder was made from the case these give)."""
    if "changed" in r["case"]:
        return r["case"]["changed"]
    words = shlex.split(r["command"])
    return _changes(case_with([words[k + 1] for k, w in enumerate(words[:-1]) if w == "--set"]))


def _window_spread(a: dict) -> str:
    """Median and range of the pressure's dominant frequency in the running windows inside the statistics'
    window, or a dash for a report made before the running frequency was kept."""
    if a.get("running_frequency") is None:
        return "—"
    inside = _windows_inside(a)
    return f"{np.median(inside):.3g} ({min(inside):.3g}–{max(inside):.3g})" if inside else "—"


def summary(root: Path = REPORT) -> str:
    """One sensitivity table of the report in ``root`` and of every report folder below it (their results.json),
    each row's changes given against the recommended settings (``root/RECOMMENDED``), the branches a report set
    beside its run in rows of their own; Markdown."""
    paths = [root / "results.json", *sorted(root.glob("*/results.json"))]
    reports = {str(p.parent.relative_to(root)): json.loads(p.read_text(encoding="utf-8")) for p in paths if p.exists()}
    if RECOMMENDED not in reports:
        raise SystemExit(f"{root}: no {RECOMMENDED}/results.json to compare the reports with")
    reference = dict(_changed(reports[RECOMMENDED]))
    case_dump = json.loads(load_case(CASE_FILE).model_dump_json())
    lines = ["# Van Wachem bed: every report in one table", "",
             f"Made by `python examples/validation/vanwachem/run.py --summary` from the report folders' results.json "
             f"on {dt.date.today().isoformat()}. Changes are against the recommended settings "
             f"([{RECOMMENDED}/]({RECOMMENDED}/): the case file with "
             + ", ".join(f"{k} = {_setting(v)}" for k, v in sorted(reference.items())) + "); a branch that a "
             "report set beside its run has a row of its own, with what it changes against the run it branched from. "
             "The experiment: 2.0–2.4 Hz (target 1.7–2.7), std ≈ 92 Pa, "
             "bed height 0.125 m (target 0.105–0.145; Lethe's example sets its highest particle beside it, fluidbed's "
             "mean H is the height below which 99 % of the particle tops lie), its oscillation ≈ 2.5–3 Hz; ΔP / weight "
             "target 0.95–1.05.", "",
             "| report | run folder | changes | window [s] | f(p 45 mm) [Hz] "
             "| 5 s windows: median (range) [Hz] | std p [Pa] | mean H [m] | highest particle [m] | f(H) [Hz] "
             "| ΔP / weight | DEM dt [µs] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = [RECOMMENDED] + [name for name in reports if name != RECOMMENDED]
    for name in order:
        r = reports[name]
        a, changes = r["analysis"], _from_recommended(_changed(r), reference, case_dump)
        rows = [(Path(r["run_dir"]).name, changes, a, _window_spread(a))]
        rows += [(Path(b["run"]).name, f"{b['kind'].replace(str(Path(b['run']).parent) + '/', '')}: {b['changes']}",
                  b, "—") for b in r["sensitivity"]]
        for folder, what, row, spread in rows:
            lines.append(f"| [{name}/]({name}/) | `{folder}` | {what} | {row['t_start']:.4g}–{row['t_end']:.4g} "
                         f"| {_num(row['pressure_frequency'], '.3g')} | {spread} | {row['pressure_std']:.3g} "
                         f"| {row['mean_bed_height']:.3f} | {_num(row.get('highest_top_mean'), '.3f')} "
                         f"| {_num(row['bed_height_frequency'], '.3g')} "
                         f"| {row['pressure_drop_ratio']:.3f} | {1e6 * r['case']['dt']:.3g} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------- the study
def study(case, run_dir: Path, out_dir: Path, t_end: float | None = None, t_start: float = T_START,
          analyze_only: bool = False, sensitivity=(), command: str = "", progress: bool = True) -> dict | None:
    """Run (or continue) ``case`` in ``run_dir`` to ``t_end`` [s] and write the report to ``out_dir``.
    Returns the results, or None when a signal stopped the run (it is checkpointed: call again)."""
    if analyze_only:
        RunFolder(run_dir).check_case(case)
        run = {"action": "none (--analyze-only)"}
    else:
        run = ensure_run(case, run_dir, t_end, progress)
        if run["stopped_by"]:
            print(f"stopped by {run['stopped_by']} at t = {run['time']:.6g} s; the same command continues the run",
                  file=sys.stderr)
            return None
    analysis = analyse(run_dir, t_start)
    series = analysis.pop("_series")
    series["running"] = running = running_frequencies(series["run"], t_start)
    analysis["running_frequency"] = {k: running[k] for k in ("window", "segment", "step")} | {
        key: {"t_mid": running[key][0].tolist(), "f": [float(f) if np.isfinite(f) else None for f in running[key][1]]}
        for key in ("pressure", "bed_height")}
    out_dir.mkdir(parents=True, exist_ok=True)
    results = {
        "command": command, "date": dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine_info(), "load_average": load_average(), "run_dir": str(run_dir), "run": run,
        "settings": {"t_start": t_start, "probe_height": PROBE_HEIGHT, "probe_x": list(PROBE_X),
                     "welch_segment": SEGMENT, "branch_settle": SETTLE},
        "case": _case_info(case), "analysis": analysis,
        "experiment": EXPERIMENT, "issue_run": ISSUE_RUN,
        "cost": run_cost(run_dir),
        "sensitivity": [other_run(case, Path(b), t_start) for b in sensitivity],
        "figures": figures(series, out_dir),
    }
    results["same_window"] = same_window(run_dir, analysis, results["sensitivity"], results["cost"])
    write_report_folder(results, out_dir, readme)
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/vanwachem"), help="the run folder (default: runs/vanwachem)")
    ap.add_argument("--t-end", type=float, help="simulated time to run to [s] (default: the case's, 10 s); a longer "
                    "one continues the run")
    ap.add_argument("--t-start", type=float, default=T_START, help=f"start-up left out [s] (default {T_START:g})")
    ap.add_argument("-o", "--output", type=Path, default=REPORT, help="report folder (default: docs/validation/vanwachem)")
    ap.add_argument("--analyze-only", action="store_true", help="do not run: analyse the run folder as it is")
    ap.add_argument("--sensitivity", action="append", default=[], metavar="RUN",
                    help="a branch of the run (fluidbed run --from RUN -o BRANCH --set ...) or a fresh run of a changed "
                         "case, reported beside it; repeatable")
    ap.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                    help="run the study with one case value changed (as fluidbed run --set), e.g. --set "
                         "contact.rolling_friction=0.025; repeatable")
    ap.add_argument("--summary", action="store_true",
                    help="do not run: write every report below -o (their results.json) into one table, "
                         "sensitivity.md there")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    if args.summary:
        (args.output / "sensitivity.md").write_text(summary(args.output), encoding="utf-8")
        return 0
    threads = os.environ.get("NUMBA_NUM_THREADS")
    command = (f"NUMBA_NUM_THREADS={threads} " if threads else "") + "python examples/validation/vanwachem/run.py " \
        + shlex.join(sys.argv[1:] if argv is None else argv)
    try:
        case = case_with(args.set)
    except CaseError as exc:
        print(f"run.py: error: {exc}", file=sys.stderr)
        return 2
    results = study(case, args.runs, args.output, args.t_end, args.t_start, args.analyze_only,
                    args.sensitivity, command, not args.quiet)
    return 130 if results is None else 0


if __name__ == "__main__":
    sys.exit(main())
