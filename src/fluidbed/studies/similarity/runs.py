"""The similarity study's simulations: for one (K, method), the packed bed, the packed branch and the fluidized run.

(a) the packed bed (:func:`fluidbed.bed.create_bed`, cached; one bed per K serves both methods):
    :func:`bed_info`;
(b) packed-branch pressure drops at U0 = 0.2, 0.4, 0.6 U_mf(Wen-Yu), particles free, fitted by
    dP = a U + b U^2 and intersected with the bed's buoyant weight per area -> U_mf
    (:func:`packed_branch`; :func:`fluidbed.analysis.fits.fit_packed_branch`);
(c), (d) a fluidized run at one U0: time-mean dP (minus the gas head) over a window after a start-up
    transient with a block-average standard error (:func:`fluidbed.analysis.averages.block_standard_error`),
    its wall time per simulated second (:meth:`fluidbed.io.run_folder.RunFolder.cost`) and particle
    count (:func:`fluidized_run`); each such run is a checkpointed run folder, so a longer window
    continues it and a stopped one is continued by the same call;
(e) where the weight goes (pressure drop, distributor load, the gas's inertia) over a window of a run
    folder (:func:`window_stats`), and the same for sensitivity branches (:func:`branch_stats`).

Pressures in Pa, velocities in m/s, times in s. Uses fluidbed's public API only.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ...analysis.averages import block_standard_error, time_mean
from ...analysis.fits import fit_packed_branch, umf_from_fit
from ...bed import create_bed
from ...case import CaseError
from ...correlations import G, sphere_volume, umf_wen_yu
from ...io.checkpoint import read_checkpoint
from ...io.frames import read_frames
from ...io.run_folder import RunFolder
from ...machine import load_average, uptime
from ...similarity import scale
from ...reporters import StepProgress
from ...simulation import Simulation
from .cases import BRANCH_SETTLE, PACKED_AVERAGE, PACKED_FRACTIONS, PACKED_RUN, fluidized_case, similarity_case

__all__ = [
    "PressureDropRecorder",
    "ValidationStopped",
    "series_interval",
    "decimate",
    "distributor_pressure_extrapolations",
    "bed_info",
    "packed_branch",
    "window_stats",
    "fluidized_run",
    "branch_stats",
]


class PressureDropRecorder:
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


def series_interval(window: float) -> float:
    """Sampling interval of the stored dP and height series of a fluidized run [s]: 2 ms, or window / 2500
    for windows over 5 s (2 ms resolves the ~0.3 s slugs; 2500 samples keep results.json small)."""
    return max(0.002, window / 2500.0)


def decimate(t: list[float], y: list[float], dt: float) -> tuple[list[float], list[float]]:
    """Every sample at least ``dt`` after the last one kept (for storage and plots)."""
    ts, ys, last = [], [], -math.inf
    for a, b in zip(t, y):
        if a - last >= dt - 1e-12:
            ts.append(round(a, 6))
            ys.append(round(b, 4))
            last = a
    return ts, ys


def bed_info(K: float, method: str, bed_spec: dict, log: Callable[[str], None]):
    """(the packed bed, the bed's fixed numbers: count, diameter, weight per area [Pa], gas head [Pa], ...) for one
    (K, method), the bed made (or found in the cache) from the case at U0 = 0."""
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


def packed_branch(K: float, method: str, u_wy: float, bed_spec: dict, log: Callable[[str], None]) -> dict:
    """(a), (b) for one (K, method): the bed's numbers and the packed-branch fit (JSON-ready)."""
    bed, out = bed_info(K, method, bed_spec, log)
    head, weight = out["gas_head_Pa"], out["weight_Pa"]
    speeds = [f * u_wy for f in PACKED_FRACTIONS]
    drops, packed_wall = [], 0.0
    for u in speeds:
        sim = Simulation(scale(similarity_case(K, method, u, bed_spec)), bed=bed)
        rec = PressureDropRecorder(head)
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


class ValidationStopped(RuntimeError):
    """A signal stopped a run of the validation; its run folder keeps a checkpoint and the same call continues it."""

    def __init__(self, run_dir: Path, time_s: float, signal_name: str):
        super().__init__(f"{run_dir}: stopped by a signal ({signal_name}) at t = {time_s:.6g} s")
        self.signal_name = signal_name


def distributor_pressure_extrapolations(p: np.ndarray, head: float, weight: float) -> dict:
    """Time-mean (pressure at the distributor - gas head) / weight from gas frames, two ways [-].

    ``p`` (frames, nx, nz), or (frames, nx, ny, nz) of a 3-D gas, [Pa] is the cell-centred pressure (outlet 0)
    at z = (k + 1/2) dz, averaged over the frames and the horizontal cells. The
    distributor (z = 0) lies half a cell below the first node: "linear" extrapolates from two rows,
    1.5 p_0 - 0.5 p_1 (the package's :meth:`GasSolver.pressure_drop`; exact for a uniform gradient),
    "quadratic" from three, (15 p_0 - 10 p_1 + 3 p_2) / 8 (exact for a gradient that changes
    linearly). Their difference measures how much the bottom half-cell's pressure is uncertain
    where the bed is denser towards the distributor.
    """
    p = np.asarray(p, dtype=float)
    rows = p.reshape(-1, p.shape[-1]).mean(axis=0)
    linear = 1.5 * rows[0] - 0.5 * rows[1]
    quadratic = (15.0 * rows[0] - 10.0 * rows[1] + 3.0 * rows[2]) / 8.0
    return {"linear": float((linear - head) / weight), "quadratic": float((quadratic - head) / weight)}


def window_stats(run_dir: Path, info: dict, u0: float, gas_density: float, head: float, t_start: float,
                 t_stop: float, sample: float | None = None) -> dict:
    """The fluidized numbers of a run folder over (t_start, t_stop] [s] (JSON-ready): mean dP - gas head
    with its block standard error, the distributor load, the gas inertia estimate, the distributor pressure
    extrapolated two ways, the bed height, and (when ``sample`` is given) the series sampled every
    ``sample`` s. ``info``: the bed's
    numbers (:func:`bed_info`); ``u0`` [m/s], ``gas_density`` [kg/m^3] and the gas head [Pa]: the run's."""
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
        inverse_eps_bottom = float(np.mean(1.0 / gas_frames["eps"][in_frames][..., 0]))  # the bottom cells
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
        ts, dps = decimate(t, dp, sample)
        _, hs = decimate(t, h, sample)
        out["series"] = {"t": ts, "dp": dps, "height": hs, "interval": sample}
    return out


def fluidized_run(K: float, method: str, u_f: float, window: float, startup: float, bed_spec: dict,
                  run_dir: Path, log: Callable[[str], None], progress: bool = False) -> dict:
    """(c), (d) for one (K, method): the fluidized run's mean dP, its error and its wall time (JSON-ready).

    The run lives in ``run_dir`` (checkpointed): a longer window later continues it, and a run
    stopped by a signal continues where it stopped (:func:`fluidbed.runner.ensure_run`). ``progress``: the
    run's progress line (simulated time, steps per second, time left), as ``fluidbed run`` shows it.
    """
    from ...runner import ensure_run  # looked up at each call (the tests stop a run through it)

    _, info = bed_info(K, method, bed_spec, log)  # makes (or finds) the cached bed the run starts from
    weight = info["weight_Pa"]
    t_end = startup + window
    load_before, uptime_before = load_average(), uptime()
    log(f"K = {K:g} ({method}): fluidized run at U0 = {u_f:.4f} m/s to t = {t_end:.3f} s in {run_dir} "
        f"(average over {startup:g}-{t_end:.3f} s); {uptime_before}")
    run = ensure_run(fluidized_case(K, method, u_f, t_end, bed_spec), run_dir, t_end, progress=progress,
                     figures=False)
    if not run["finished"]:
        raise ValidationStopped(run_dir, run["time"], run["stopped_by"])
    load_after, uptime_after = load_average(), uptime()
    folder = RunFolder(run_dir)
    state = read_checkpoint(folder / folder.CHECKPOINT)
    steps, gas_steps, t_run = int(state["dem_n_steps"]), int(state["n_advances"]), float(state["time"])
    cost = folder.cost()
    wall = cost["wall_s"]
    n = info["count"]
    stats = window_stats(run_dir, info, u_f, info["gas_density"], info["gas_head_Pa"], startup, t_end,
                         series_interval(window))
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


def branch_stats(branch: Path, runs: dict, outdir: Path, log: Callable[[str], None],
                 settle: float = BRANCH_SETTLE) -> dict:
    """The fluidized numbers of a sensitivity branch of one of the fluidized runs (``fluidbed run --from``),
    from ``settle`` [s] after its branch point to its end, beside its source over the same interval when
    the source covers it (JSON-ready)."""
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
    stats = window_stats(branch, info, case.gas.u0, scaled.gas_density, scaled.gas_density * G * case.domain.lz,
                         t_start, t_stop)
    src = runs[key]["fluidized"]
    beside = None
    if src["t_end"] >= t_stop - 1e-9:
        beside = window_stats(source, info, src["u0"], info["gas_density"], info["gas_head_Pa"], t_start, t_stop)
    log(f"sensitivity {branch} (of K{key[0]:g}_{key[1]}, {changes}): dP = {stats['dp_over_weight']:.4f} x weight")
    return {"run": str(branch), "source": f"K{key[0]:g}_{key[1]}", "K": key[0], "label": key[1], "changes": changes,
            "t_branch": t_branch, "t_start": t_start, "t_end": t_stop, "stats": stats, "source_same_interval": beside}


