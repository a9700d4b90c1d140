"""Time the DEM's kernels one by one on a run folder's checkpoint: the parts of a list rebuild and a step's pair
loop and wall pass, each called alone and repeated (median of the calls after the first two).

The state is the checkpoint's (a developed bubbling bed, where the speed work matters): its spheres, their half
list and its history. Each kernel is called on copies of what it writes, so every call starts from the same
arrays. The kernels run warm (one after another), so the figures are a lower bound on what they cost inside a
run, where the steps in between push the bed's arrays out of the caches; `fluidbed bench bed` gives the split
in the run. Two trees compare through PYTHONPATH (say, a `git worktree` of the commit before a change), the long
runs stopped:

    .venv/bin/python benchmarks/list_kernels.py RUN [--reps 22] [--threads 1 2] [--json OUT]

RUN: a run folder with a checkpoint (e.g. one of `fluidbed validate paper --K 16`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numba
import numpy as np

from fluidbed.bench import simulation_at
from fluidbed.case import case_from_dict
from fluidbed.dem.forces import body_forces, pair_forces
from fluidbed.dem.integrate import walls_kick_drift
from fluidbed.dem.neighbors import SCAN_BLOCK, _fill_rows, build_pair_list, carry_history, sort_by_cell
from fluidbed.io.checkpoint import read_checkpoint
from fluidbed.machine import load_average, machine_info
from fluidbed.runner import CHECKPOINT, run_folder_case


def _median_ms(times: list[float]) -> float:
    return float(np.median(times[2:] if len(times) > 4 else times)) * 1e3


def time_kernels(dem, reps: int) -> dict[str, float]:
    """Median wall time [ms] of each kernel on the engine's present state, on numba's present thread count."""
    c = dem.contact
    p0, p1, p2 = dem._params
    grid = dem._grid
    perm, cell_start = sort_by_cell(dem.pos, grid)
    pos, radius = dem.pos[perm], dem.radius[perm]
    capacity = dem._row_capacity
    row_start, neighbor = build_pair_list(pos, radius, dem.skin, grid, cell_start, capacity)
    rows = np.empty((dem.n, capacity), dtype=np.int32)
    count = np.empty(dem.n, dtype=np.int64)
    threads = numba.get_num_threads()
    stripe_cost = np.zeros(dem.stripes.shape[0] - 1, dtype=np.int64)

    def sort():
        sort_by_cell(dem.pos, grid)

    def fill():
        _fill_rows(pos, radius, dem.skin, grid.order, grid.counts, grid.inv_size, cell_start, rows, count, SCAN_BLOCK)

    def carry():
        carry_history(perm, row_start, neighbor, dem.row_start, dem.neighbor, dem.history,
                      np.empty((neighbor.shape[0], 3)))

    def pairs():
        force, torque = np.empty_like(dem.force), np.empty_like(dem.torque)
        body_forces(dem.mass, dem.gravity, dem.external_force, dem.external_torque, force, torque)
        pair_forces(dem.pos, dem.vel, dem.omega, dem.radius, dem.inv_mass, dem.row_start, dem.neighbor,
                    dem._last_force, dem.history.copy(), dem.stripes, stripe_cost, threads, dem._law, p0, p1, p2,
                    c.tangential_damping_ratio, c.friction, c.rolling_friction, dem._reach, dem.dt, force, torque)

    def walls():
        walls_kick_drift(dem.pos.copy(), dem.vel.copy(), dem.omega.copy(), dem.radius, dem.mass, dem._last_force,
                         dem.box, dem._wall_active, dem._wall_params, dem._wall_friction, dem._law,
                         c.tangential_damping_ratio, c.rolling_friction, dem.dt, dem.wall_history.copy(),
                         dem.force.copy(), dem.torque.copy(), dem.inv_mass, dem.inv_inertia, True, dem.pos_at_build)

    kernels = {"sort": sort, "row fill": fill, "history carry": carry, "body + pair forces": pairs,
               "walls, kicks, drift": walls}
    times: dict[str, list[float]] = {k: [] for k in kernels}
    for _ in range(reps):
        for name, kernel in kernels.items():
            start = time.perf_counter()
            kernel()
            times[name].append(time.perf_counter() - start)
    return {k: _median_ms(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a run folder with a checkpoint")
    ap.add_argument("--reps", type=int, default=22, help="calls of each kernel (the first two are not counted)")
    ap.add_argument("--threads", type=int, nargs="+", default=[numba.get_num_threads()], help="numba threads")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    args = ap.parse_args()
    state = read_checkpoint(args.run / CHECKPOINT)
    dem = simulation_at(case_from_dict(run_folder_case(args.run)), state).dem
    out = {"run": str(args.run), "t_s": dem.time, "n_particles": dem.n,
           "list_entries_per_particle": dem.neighbor.shape[0] / dem.n, "load_average_start": load_average(),
           "machine": machine_info(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "ms": {}}
    for threads in args.threads:
        numba.set_num_threads(threads)
        out["ms"][str(threads)] = time_kernels(dem, args.reps)
    out["load_average_end"] = load_average()
    names = list(next(iter(out["ms"].values())))
    print(f"{dem.n} spheres at t = {dem.time:.4f} s, {out['list_entries_per_particle']:.2f} list entries per sphere; "
          f"median ms of {args.reps - 2} calls, {out['date']}, load {out['load_average_start']}")
    print("| threads | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for threads, ms in out["ms"].items():
        print(f"| {threads} | " + " | ".join(f"{ms[k]:.1f}" for k in names) + " |")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
