"""Cost of one simulated second of the paper's bed at K = 16, split into DEM, gas and coupling.

A slice of the bed (full height, ``--width`` wide, the real depth 0.037 m) is filled, settled and run
fluidized; the per-particle DEM cost and the per-cell gas cost are then scaled to the full 1 m width.
A separate timing of one gas step on the full 60 x 120 grid checks the gas extrapolation.

    .venv/bin/python benchmarks/paper_bed_cost.py --width 0.1 --t 0.2 [--K 16]
"""

import argparse
import json
import platform
import time

import numba
import numpy as np

from fluidbed.case import load_embedded
from fluidbed.gas.grid import Grid2D
from fluidbed.gas.solver import GasSolver
from fluidbed.similarity import scale
from fluidbed.simulation import Simulation


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--K", type=float, default=16.0)
    ap.add_argument("--width", type=float, default=0.1, help="slice width [m]")
    ap.add_argument("--t", type=float, default=0.2, help="simulated seconds timed after 0.05 s of start-up")
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu", help="where the particles are computed")
    ap.add_argument("--json", help="write the result here")
    args = ap.parse_args()
    full = load_embedded("paper_pseudo2d")
    nx_full = full.gas.nx
    nx = max(2, round(nx_full * args.width / full.domain.lx))
    case = full.model_copy(update={
        "domain": full.domain.model_copy(update={"lx": args.width}),
        "gas": full.gas.model_copy(update={"nx": nx}),
        "similarity": full.similarity.model_copy(update={"K": args.K}),
        "device": args.device,
    })
    scaled = scale(case)
    t0 = time.perf_counter()
    sim = Simulation(scaled)
    t_bed = time.perf_counter() - t0
    sim.run(0.05)
    for k in sim.coupling.timing:
        sim.coupling.timing[k] = 0.0
    steps0, t_sim0 = sim.dem.n_steps, sim.time
    t0 = time.perf_counter()
    sim.run(0.05 + args.t)
    wall = time.perf_counter() - t0
    simulated = sim.time - t_sim0
    split = {k: v / simulated for k, v in sim.coupling.timing.items()}
    scale_x = full.domain.lx / args.width
    # one gas step on the full grid with a bed-like void fraction
    grid = Grid2D(nx_full, full.gas.nz, full.domain.lx, full.domain.lz, full.domain.ly)
    solver = GasSolver(grid, scaled.gas_density, scaled.gas_viscosity, scaled.u0)
    eps = np.where(grid.z_centres[None, :] < 1.0, 0.42, 1.0) * np.ones((grid.nx, 1))
    solver.step(1e-4, eps)
    t0 = time.perf_counter()
    for _ in range(10):
        solver.step(1e-4, eps)
    gas_step_full = (time.perf_counter() - t0) / 10
    gas_steps_per_s = sim.n_advances / max(sim.time, 1e-12)
    result = {
        "K": args.K, "slice_width_m": args.width, "slice_particles": sim.dem.n, "slice_cells": nx * full.gas.nz,
        "bed_creation_s": t_bed, "dt_dem": sim.dem.dt, "substeps": sim.coupling.substeps(),
        "simulated_s": simulated, "wall_s": wall, "wall_per_simulated_s_slice": wall / simulated,
        "split_per_simulated_s_slice": split,
        "gas_plus_coupling_over_dem": (split["gas"] + split["coupling"]) / split["dem"],
        "full_bed_particles_estimate": int(sim.dem.n * scale_x),
        "full_bed_wall_per_simulated_s_estimate": {
            "dem": split["dem"] * scale_x, "coupling": split["coupling"] * scale_x,
            "gas_from_slice": split["gas"] * scale_x,
            "gas_from_full_grid_step": gas_step_full * gas_steps_per_s,
        },
        "gas_step_full_grid_s": gas_step_full,
        "device": args.device, "threads": numba.get_num_threads(), "python": platform.python_version(), "numba": numba.__version__,
        "date": time.strftime("%Y-%m-%d"),
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
