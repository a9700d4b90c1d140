"""The similarity study's driver (``fluidbed validate similarity``): the small bed at K = 1, 2, 4, compared with K = 1.

One real bed (``slab.toml``: glass spheres d_O = 1 mm, 2600 kg/m^3, in air, a 0.032 x 0.012 x 0.2 m slab,
10 240 real particles, gas grid 4 x 50) is simulated at K = 1, 2, 4 with both similarity methods
(docs/physics.md §3; at K = 1 the two methods are the same run). For each (K, method) (:mod:`.runs`):

(a) the packed bed; (b) the packed branch and its U_mf, in the slab of the fluidized runs and in the
same bed made wider and deeper (``umf_box.toml``: 16 d across both ways at K = 4), whose U_mf the
criterion uses -- a bed a few diameters across packs loosely against its walls, which moves U_mf by
itself; (c) a fluidized run at one U0 for every K, 2 x max(U_mf(Wen-Yu), the U_mf fitted at K = 1)
(this slab packs looser than Wen-Yu's deep beds, so 2 U_mf(Wen-Yu) would barely fluidize it), each a
checkpointed run folder (``OUTDIR/runs/K{K}_{method}/``); (d) its wall time per simulated second; (e)
where the weight goes, and sensitivity branches of the fluidized runs beside their sources.

Then (:func:`summarise`) the ratios to K = 1 (pass: dP within 3 %, U_mf in the larger box within 10 %),
the exponent of wall time per simulated second against K (ideal 4.5), and "Table 2 of fluidbed": the
paper's bed at K = 1, 4, 8, 16, 32 with nominal counts and loads extrapolated from this machine's
measured cost (:func:`fluidbed.studies.paper.paper_table`, :mod:`fluidbed.cost`). The report:
:mod:`.report`.

Walls: frictionless (particle-wall mu = 0) for every run, so that the side walls carry no
weight in the fluidized runs and all runs start from the same packed bed; particle-particle
friction is the Tsuji value 0.3. All pressures are in Pa, velocities in m/s, times in s.
Uses fluidbed's public API only.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Sequence

from ...analysis.averages import (
    BLOCK_LENGTHS,
    LONGEST_BLOCKS,
    MIN_BLOCKS,
    ratio_stderr,
    startup_sensitivity,
)
from ...analysis.fits import fit_power_law
from ...correlations import umf_wen_yu
from ...cost import fit_step_cost
from ...machine import machine_info, uptime
from ..paper import paper_table
from .cases import (
    DP_TOLERANCE,
    FLUIDIZED_FACTOR,
    FORMAT,
    PACKED_AVERAGE,
    PACKED_FRACTIONS,
    PACKED_RUN,
    REAL_BED,
    SENSITIVITY_STARTUPS,
    STARTUP,
    UMF_BED,
    UMF_TOLERANCE,
    default_window,
)
from .report import write_report
from .runs import branch_stats, fluidized_run, packed_branch

__all__ = ["validate_similarity", "summarise", "ratio_checks"]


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
        dp_err = ratio_stderr(r["dp"], r["dp_stderr"], ref["dp"], ref["dp_stderr"])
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
    base = {"format": FORMAT, "bed": real, "packed_fractions": list(PACKED_FRACTIONS),
            "packed_run": PACKED_RUN, "packed_average": PACKED_AVERAGE}
    runs: dict[tuple[float, str], dict] = {}

    def packed(K: float, method: str, label: str, spec: dict, name: str) -> dict:
        settings = dict(base, bed=dict(REAL_BED, **spec), K=K, method=method)
        path = outdir / "runs" / f"K{K:g}_{label}.{name}.json"
        result = _stored(path, settings, reuse)
        if result is None:
            result = packed_branch(K, method, u_wy, spec, log)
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
            result = fluidized_run(K, method, u_f, window_of(K), startup, bed_spec,
                                   outdir / "runs" / f"K{K:g}_{label}", log, progress=progress)
            _store(path, settings, result)
        else:
            log(f"K = {K:g} ({label}): fluidized run reused from {path}")
        runs[(K, label)]["fluidized"] = result
    results = summarise(runs, methods, u_wy, real, startup, umf_spec and dict(REAL_BED, **umf_spec))
    results["sensitivity"] = [branch_stats(Path(b), runs, outdir, log) for b in sensitivity]
    results["settings"]["fluidized_u0"] = u_f
    results["settings"]["numba_threads"] = numba.get_num_threads()
    results["date"] = t_start.isoformat(timespec="seconds")
    results["total_wall_s"] = time.perf_counter() - started
    results["uptime_start"] = uptime_start
    results["uptime_end"] = uptime()
    results["machine"] = machine_info()
    results["command"] = command or (
        f"fluidbed validate similarity  (equivalently: python -c \"from fluidbed.studies.similarity import "
        f"validate_similarity; validate_similarity('{outdir}')\")")
    write_report(results, outdir, benchmark_path, log)
    log(f"done in {results['total_wall_s'] / 60:.1f} min; wrote {outdir}")
    return results




def summarise(runs: dict, methods: Sequence[str], u_wy: float, real: dict, startup: float,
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
        row["ratio_stderr"] = ratio_stderr(row["dp"], row["dp_stderr"], ref["dp"], ref["dp_stderr"])
    return {
        "format": FORMAT,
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


