"""The paper study's report: ``README.md`` and ``results.json`` of :func:`fluidbed.studies.paper.validate_paper`.

The report folder gets ``README.md``, ``results.json`` (SI units) and ``analysis/`` (the figures,
CSV files and summary of the analysis, written by the driver); a hand-written ``discussion.md`` there
is appended to the README.
"""

from __future__ import annotations

from pathlib import Path

from ..formatting import fraction, number, table_head, table_row, with_notes, write_report_folder
from .reference import THRESHOLDS, TOLERANCE, TRACER_DT, VELOCITY_WINDOW

__all__ = ["write_report"]

FIGURES = {
    "void_fraction_series.png": "Fig. 4-like: void-fraction snapshots, 0.1 s apart (bubbles outlined)",
    "flow_pattern.png": f"Fig. 5-like flow pattern: particles at the top of the bed at T0 (black) and at "
                        f"T0 + {TRACER_DT:g} s",
    "pressure.png": "pressure drop (and bed height) series and the spectrum of the pressure drop",
    "void_fraction.png": "the last void-fraction frame with the particles",
    "bubble_crossings.png": "bubbles crossing the measuring height: diameter against time, with the size filter",
}
"""Captions of the analysis figures in the README, by file name."""


def _table3_lines(rows: list[dict]) -> list[str]:
    lines = table_head("quantity", "experiment", "paper K = 4", "paper K = 16", "fluidbed ± SE", "error vs experiment",
                       "n", f"within {100 * TOLERANCE:g} %?")
    for r in rows:
        value = number(r["value"], ".4g") + ("" if r["stderr"] is None else f" ± {r['stderr']:.2g}")
        error = "—" if r["error_percent"] is None else f"{r['error_percent']:+.1f} %"
        lines.append(f"| {r['label']} [{r['unit']}] | {r['experiment']:g} | {r['paper_K4']:g} | {r['paper_K16']:g} "
                     f"| {value} | {error} | {number(r['count'], 'd')} | {'yes' if r['within'] else 'no'} |")
    return lines


def _table2_lines(results: dict) -> list[str]:
    lines = table_head("K", "d [mm]", "particles (height-mode estimate)", "paper's nominal count", "DEM dt [s]",
                       "estimated wall per simulated s", "ideal load K^-4.5", "paper (measured load)",
                       "measured wall per simulated s", "measured load (vs estimate at K = 1)")
    for r in results["table2"]:
        measured = r.get("measured_wall_per_simulated_s")
        if "error" in r:
            lines.append(table_row(f"{r['K']:g}", r["error"], *["—"] * 8))
            continue
        lines.append(table_row(
            f"{r['K']:g}", f"{1e3 * r['diameter']:.3g}", f"{r['count']:,}", f"{r['count_nominal']:,}", f"{r['dt']:.3g}",
            f"{r['estimated_wall_per_simulated_s']:.3g} s", fraction(r["ideal_load"]),
            fraction(r["paper_load"]) if r["paper_load"] else "—", "—" if measured is None else f"{measured:.3g} s",
            fraction(r["measured_load"]) if r["measured_load"] else "—"))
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
            cells = [f"{number(st[k], '.3g')} ± {number(st[k + '_se'], '.2g')}"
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
        f"fluidbed {m['fluidbed']}, numpy {m['numpy']}, numba {m['numba']} ({m['numba_threads']} thread{'' if m['numba_threads'] == 1 else 's'}), "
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
        f"- particles filled: {number(c['particles'], ',')} (estimate before filling: {c['particles_estimate']:,}), "
        f"d = {1e3 * c['diameter']:.4g} mm (real {1e3 * c['diameter_real']:.4g} mm), "
        f"ρp = {c['particle_density']:g} kg/m³; "
        f"box {' × '.join(f'{v:g}' for v in c['domain'])} m, static bed height {number(c['static_bed_height'], 'g')} m",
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
        f"{number(x['mean_diameter'])} m (ratio {number(x['diameter_over_darton'])}).",
        f"- consistency f_b (π D_b²/4) / (U0 − U_mf) = {number(x['consistency_ratio'])}"
        f"{'' if x['consistency_ratio_se'] is None else ' ± ' + format(x['consistency_ratio_se'], '.2g')} "
        f"(experiment ≈ {x['consistency_ratio_experiment']:g}).",
        f"- mean pressure drop (distributor − outlet) {number(p['mean_pressure_drop'], '.5g')} Pa "
        f"(std {number(p['std_pressure_drop'])} Pa) against the bed weight M g / A = {p['bed_weight']:.5g} Pa: "
        f"ratio {number(p['ratio'], '.4f')}; without the gas head ρf g lz = {p['gas_head']:.4g} Pa: "
        f"{number(p['ratio_without_head'], '.4f')}"
        + ("" if p.get("distributor_load_ratio") is None else
           f"; the distributor carries {number(p['distributor_load_ratio'], '.4f')} of the weight (mean contact load "
           f"{number(p['mean_distributor_load'], '.4g')} Pa, over the part of the run that recorded it)") + ".",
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
        caption = FIGURES.get(Path(f).name, Path(f).name)
        if Path(f).name == "flow_pattern.png" and tr:
            caption += f" (T0 = {tr['t0']:.4g} s, shown at {tr['t1']:.4g} s)"
        lines += [f"- {caption}: [{f}]({f})"]
    if results["analysis_notes"]:
        lines += ["", "Notes of the analysis:", "", *(f"- {n}" for n in results["analysis_notes"])]
    lines.append("")
    return with_notes(lines, "## Discussion", results.get("discussion"))


def write_report(results: dict, out_dir: str | Path) -> None:
    """Write ``README.md`` and ``results.json`` of ``results`` into ``out_dir``; a ``discussion.md`` there
    (hand-written notes, kept across regenerations) is appended to the README."""
    write_report_folder(results, out_dir, _readme)
