"""Benchmarks behind ``fluidbed bench``.

``bench_dem``: the settled slab bed of the side-by-side LAMMPS benchmark (benchmarks/README.md:
spheres d = 4.64 mm, 2610 kg/m^3, box 1.0 x 0.037 x 2.0 m with six walls, k_n = 800 N/m,
k_t = 2/7 k_n, e = 0.9, mu_f = 0.3, tangential history, skin 1 mm, dt = 5e-5 s), settled once
(cached) and then timed.

``bench_bed``: the coupled bed of a case (by default a slice of the paper's bed) in a developed
bubbling state -- the state users run -- timed end to end, with the split of the wall time.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from .bed import PackedBed, bed_cache_dir
from .case import Case, CaseError, case_from_dict
from .dem.fill import lattice_fill, settle
from .dem.system import ContactParameters, DEMSystem
from .device import make_device
from .io.checkpoint import read_checkpoint, write_checkpoint
from .machine import load_average, machine_info
from .similarity import scale
from .reporters import FrameReporter, ProgressReporter
from .simulation import Simulation

__all__ = ["bench_dem", "bench_bed", "slice_case", "simulation_at"]

BENCH_D = 4.64e-3
BENCH_RHO = 2610.0
BENCH_BOX = (1.0, 0.037, 2.0)
BENCH_SKIN = 1.0e-3
BENCH_DT = 5.0e-5


def _settled_bed(n: int, progress: bool) -> np.ndarray:
    path = bed_cache_dir() / f"bench_slab_{n}.npy"
    if path.exists():
        return np.load(path)
    box = np.array(BENCH_BOX)
    pos = lattice_fill(box, n, BENCH_D, np.random.default_rng(4711))
    system = DEMSystem(box, pos, 0.5 * BENCH_D, BENCH_RHO, skin=BENCH_SKIN, dt=1.0e-4)
    report = (lambda done, total: print(f"settling {done}/{total} steps", flush=True)) if progress else None
    settle(system, 0.5, chunk=500, progress=report)  # as settle.in: 5000 steps of 1e-4 s
    system.dt = BENCH_DT
    system.step(1000)
    pos = system.by_id(system.pos)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, pos)
    return pos


MAX_STEPS = 10**7
"""The most timed steps ``bench dem`` takes."""


def bench_capacity() -> int:
    """The most particles the slab box holds in the loose lattice it is filled from."""
    from .checks import lattice_capacity

    per_layer, layers = lattice_capacity(BENCH_BOX, BENCH_D)
    return per_layer * layers


def bench_dem(n: int = 100_000, steps: int = 500, progress: bool = False, device: str = "cpu") -> dict:
    """Particle-steps per second and bytes per particle of the DEM on the settled slab bed.

    ``device`` "cuda" times :class:`fluidbed.cuda.dem.CudaDEMSystem` (the bed is settled on the CPU).
    Raises CaseError (``--n``, ``--steps``: one line with the allowed range) before anything runs for
    ``n`` outside 1 .. :func:`bench_capacity` or ``steps`` outside 1 .. :data:`MAX_STEPS`.
    """
    from .case import CaseError

    problems, capacity = [], bench_capacity()
    if not 1 <= n <= capacity:
        problems.append(f"--n = {n}: out of range (allowed: an integer >= 1 and <= {capacity:,}, "
                        "the particles the slab box holds)")
    if not 1 <= steps <= MAX_STEPS:
        problems.append(f"--steps = {steps}: out of range (allowed: an integer >= 1 and <= {MAX_STEPS:,})")
    if problems:
        raise CaseError("\n".join(problems))
    engine = make_device(device)
    system_class, where = engine.dem_system_class(), engine.describe()
    pos = _settled_bed(n, progress)
    system = system_class(np.array(BENCH_BOX), pos, 0.5 * BENCH_D, BENCH_RHO, contact=ContactParameters(),
                          skin=BENCH_SKIN, dt=BENCH_DT)
    system.step(20)  # compile and warm the caches
    system.synchronize()
    rebuilds = system.n_rebuilds
    t0 = time.perf_counter()
    system.step(steps)
    system.synchronize()
    elapsed = time.perf_counter() - t0
    return {
        "n_particles": int(system.n),
        "steps": int(steps),
        "seconds": elapsed,
        "particle_steps_per_s": system.n * steps / elapsed,
        "bytes_per_particle": system.bytes_per_particle(),
        "rebuilds": int(system.n_rebuilds - rebuilds),
        "device": device,
        "ran_on": where,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


# ---------------------------------------------------------------------------- the bubbling bed
DEVELOPED_FORMAT = 1
"""Version of the cached developed states (part of their key)."""


def slice_case(case: Case, width: float) -> Case:
    """``case`` cut to a slice ``width`` [m] wide (x), with as many gas cells across it as the full bed has
    per metre (at least 2) and, for a bed given by ``count``, the count in proportion."""
    from .case import CaseError

    lx = case.domain.lx
    if not (math.isfinite(width) and 0.0 < width <= lx):
        raise CaseError(f"--width = {width}: out of range (allowed: a number > 0 and <= the case's domain.lx = {lx} m)")
    data = json.loads(case.model_dump_json())
    data["domain"]["lx"] = width
    data["gas"]["nx"] = max(2, round(case.gas.nx * width / lx))
    if case.particles.count is not None:
        data["particles"]["count"] = max(1, round(case.particles.count * width / lx))
    data["name"] = f"{case.name}_slice{width:g}"
    return case_from_dict(data)


def _developed_state(case: Case, develop: float, progress: bool) -> dict:
    """The state of ``case`` run for ``develop`` [s] from its packed bed (cached in the bed cache)."""
    spec = json.dumps({"case": json.loads(case.model_dump_json(exclude_none=True)), "develop": develop,
                       "format": DEVELOPED_FORMAT}, sort_keys=True)  # (a new optional key keeps the cache)
    path = bed_cache_dir() / f"developed_{hashlib.sha256(spec.encode()).hexdigest()[:20]}.npz"
    if path.exists():
        return read_checkpoint(path)
    sim = Simulation(scale(case))
    if progress:
        sim.add_reporter(ProgressReporter(develop))
    sim.run(develop)
    if sim.stop_signal is not None:
        raise KeyboardInterrupt("bench bed: interrupted while the bed was developing (nothing cached)")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_checkpoint(path, sim.state_dict())
    return read_checkpoint(path)


def _contacts(state: dict) -> int:
    """Touching pairs of a state's half list."""
    pos, radius, row_start, neighbor = (state[f"dem_{k}"] for k in ("pos", "radius", "row_start", "neighbor"))
    i = np.repeat(np.arange(pos.shape[0]), np.diff(row_start))
    gap = np.linalg.norm(pos[i] - pos[neighbor], axis=1) - radius[i] - radius[neighbor]
    return int(np.count_nonzero(gap < 0.0))


def simulation_at(case: Case, state: dict) -> Simulation:
    """The (unscaled) ``case`` as a :class:`Simulation` in the checkpoint ``state`` (a run folder's, or a developed
    state of :func:`bench_bed`)."""
    sim = Simulation(scale(case), bed=PackedBed(state["dem_pos"], state["dem_radius"]))
    sim.load_state_dict(state)
    return sim


def bench_bed(case: Case, t: float = 0.2, develop: float = 2.0, source: str | Path | None = None,
              progress: bool = False) -> dict:
    """End-to-end throughput of the coupled bed in a developed bubbling state, and where the time goes.

    The bed starts from ``source``'s checkpoint (a run folder) or from ``case`` run for ``develop``
    simulated seconds (cached), and is timed over ``t`` simulated seconds with everything a run
    does: DEM, list rebuilds, coupling, gas, the stability checks and the frame output (to a
    temporary folder). ``particle_steps_per_s`` is N x DEM steps / wall time; ``split`` is the wall
    time per simulated second [s/s] of each part, and ``rebuild_split`` that of the list rebuilds' parts
    (:data:`fluidbed.dem.system.REBUILD_PARTS`; on the GPU, whose list build is not split, zeros).
    """
    from .runner import CHECKPOINT, run_folder_case

    if not (math.isfinite(t) and 0.0 < t <= 1.0e3):
        raise CaseError(f"--t = {t}: out of range (allowed: a number > 0 and <= 1000, in simulated s)")
    if source is not None:
        source = Path(source)
        case = case_from_dict(run_folder_case(source))
        state = read_checkpoint(source / CHECKPOINT)
    else:
        if not (math.isfinite(develop) and 0.0 <= develop <= 1.0e3):
            raise CaseError(f"--develop = {develop}: out of range (allowed: a number >= 0 and <= 1000, in simulated s)")
        state = _developed_state(case, develop, progress)
    sim = simulation_at(case, state)
    scaled = sim.scaled
    if sim.coupling is None:
        raise CaseError(f"case {case.name}: the gas is not enabled; bench bed times the coupled bed "
                        "(bench dem times the DEM alone)")
    load_start = load_average()
    with tempfile.TemporaryDirectory(prefix="fluidbed-bench-") as tmp:
        sim.add_reporter(FrameReporter(Path(tmp) / "frames.h5", case.time.frame_interval,
                                       case.time.particle_frame_interval))
        t0 = sim.time
        sim.run(t0 + min(0.01, 0.1 * t))  # compile, warm the caches
        dem, coupling = sim.dem, sim.coupling
        for timing in (dem.timing, dem.rebuild_timing, coupling.timing, sim.timing):
            for k in timing:
                timing[k] = 0.0
        steps0, rebuilds0, advances0, time0 = dem.n_steps, dem.n_rebuilds, sim.n_advances, sim.time
        if progress:
            sim.add_reporter(ProgressReporter(time0 + t))
        clock = time.perf_counter()
        sim.run(time0 + t)
        dem.synchronize()
        wall = time.perf_counter() - clock
    if sim.stop_signal is not None:
        raise KeyboardInterrupt("bench bed: interrupted")
    simulated = sim.time - time0
    steps = dem.n_steps - steps0
    rebuilds = dem.n_rebuilds - rebuilds0
    parts = {**{k: v for k, v in dem.timing.items() if k != "external"},
             "gas_force": dem.timing["external"], "coupling": coupling.timing["coupling"],
             "gas": coupling.timing["gas"], "checks": sim.timing["checks"], "output": sim.timing["output"]}
    parts["other"] = max(wall - sum(parts.values()), 0.0)
    final = sim.state_dict()
    speed = np.linalg.norm(sim.dem.vel, axis=1)
    return {
        "case": case.name, "K": scaled.K, "width_m": case.domain.lx, "n_particles": int(dem.n),
        "t_start_s": time0, "simulated_s": simulated, "wall_s": wall, "dem_steps": int(steps),
        "dt_dem_s": dem.dt, "skin_m": float(dem.skin),
        "particle_steps_per_s": dem.n * steps / wall,
        "wall_per_simulated_s": wall / simulated,
        "split": {k: v / simulated for k, v in parts.items()},
        "rebuilds": int(rebuilds), "steps_per_rebuild": steps / rebuilds if rebuilds else None,
        "rebuild_split": {k: v / simulated for k, v in dem.rebuild_timing.items()},
        "gas_steps": int(sim.n_advances - advances0),
        "dem_steps_per_gas_step": steps / max(sim.n_advances - advances0, 1),
        "list_entries_per_particle": final["dem_neighbor"].shape[0] / dem.n,
        "contacts_per_particle": _contacts(final) / dem.n,
        "speed_quantiles_m_s": {q: float(np.quantile(speed, float(q))) for q in ("0.5", "0.9", "0.99", "1.0")},
        "device": dem.device, "load_average": {"start": load_start, "end": load_average()},
        "machine": machine_info(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
