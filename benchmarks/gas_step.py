"""Time one gas step of the paper's full grid (60 x 120) at K = 16, and the share of the pressure solve.

A bed-like void fraction (0.42 below 1 m, 1 above), 20 steps of 1e-4 s after one warm-up step.

    .venv/bin/python benchmarks/gas_step.py
"""

import json
import time

import numpy as np

from fluidbed.case import load_embedded
from fluidbed.gas.grid import Grid2D
from fluidbed.gas.solver import GasSolver
from fluidbed.similarity import scale


def main(steps: int = 20) -> dict:
    case = load_embedded("paper_pseudo2d")
    scaled = scale(case, K=16.0)
    grid = Grid2D(case.gas.nx, case.gas.nz, case.domain.lx, case.domain.lz, case.domain.ly)
    solver = GasSolver(grid, scaled.gas_density, scaled.gas_viscosity, scaled.u0)
    eps = np.where(grid.z_centres[None, :] < 1.0, 0.42, 1.0) * np.ones((grid.nx, 1))
    solver.step(1e-4, eps)
    solve = solver._solve_pressure
    spent = [0.0]

    def timed(*args):
        t = time.perf_counter()
        out = solve(*args)
        spent[0] += time.perf_counter() - t
        return out

    solver._solve_pressure = timed
    t0 = time.perf_counter()
    for _ in range(steps):
        solver.step(1e-4, eps)
    step = (time.perf_counter() - t0) / steps
    return {"grid": [grid.nx, grid.nz], "gas_step_ms": 1e3 * step, "pressure_solve_ms": 1e3 * spent[0] / steps,
            "date": time.strftime("%Y-%m-%d %H:%M")}


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
