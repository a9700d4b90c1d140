"""Time gas steps, and the share of the pressure solve, on a bed-like void fraction.

* ``--grid 2d`` (default): the paper's full grid (60 x 120) at K = 16, eps 0.42 below 1 m and 1 above,
  steps of 1e-4 s (the banded Cholesky solve of fluidbed.gas.pressure);
* ``--grid 3d``: a 40 x 40 x 80 grid over a 0.3 x 0.3 x 0.6 m box of the paper's glass at K = 32, a
  packed bed (eps 0.42) up to 0.3 m with three spherical bubbles (eps 0.9, 0.06 m across) and gas above,
  Gidaspow's drag on the faces for particles at rest, steps of half the stable step (the multigrid
  conjugate-gradient solve, fluidbed.gas.pressure.AMGPressureSolver); the void fraction changes by a
  little at every step, as in a run.

    .venv/bin/python benchmarks/gas_step.py [--grid 2d|3d] [--steps N]
"""

import argparse
import json
import os
import platform
import time

import numpy as np

import fluidbed.gas.solver as solver_2d
from fluidbed.case import load_embedded
from fluidbed.gas.drag import beta, drag_law_code
from fluidbed.gas.grid import Grid2D, Grid3D
from fluidbed.gas.solver import GasSolver
from fluidbed.gas.solver3d import GasSolver3D, face_void_fraction_3d
from fluidbed.machine import load_average
from fluidbed.similarity import scale


class Timed:
    """A callable that adds its wall time to ``spent`` [s]."""

    def __init__(self, function):
        self.function, self.spent = function, 0.0

    def __call__(self, *args, **kwargs):
        t = time.perf_counter()
        out = self.function(*args, **kwargs)
        self.spent += time.perf_counter() - t
        return out


def step_2d(steps: int) -> dict:
    case = load_embedded("paper_pseudo2d")
    scaled = scale(case, K=16.0)
    grid = Grid2D(case.gas.nx, case.gas.nz, case.domain.lx, case.domain.lz, case.domain.ly)
    solver = GasSolver(grid, scaled.gas_density, scaled.gas_viscosity, scaled.u0)
    eps = np.where(grid.z_centres[None, :] < 1.0, 0.42, 1.0) * np.ones((grid.nx, 1))
    solver.step(1e-4, eps)
    timed = Timed(solver_2d.solve_pressure)
    solver_2d.solve_pressure = timed
    t0 = time.perf_counter()
    for _ in range(steps):
        solver.step(1e-4, eps)
    step = (time.perf_counter() - t0) / steps
    return {"grid": [grid.nx, grid.nz], "gas_step_ms": 1e3 * step, "pressure_solve_ms": 1e3 * timed.spent / steps}


def step_3d(steps: int) -> dict:
    case = load_embedded("paper_pseudo2d")
    scaled = scale(case, K=32.0)
    grid = Grid3D(40, 40, 80, 0.3, 0.3, 0.6)
    x, y, z = np.meshgrid(*(grid.centres(a) for a in range(3)), indexing="ij")
    eps = np.where(z < 0.3, 0.42, 1.0)
    for cx, cy, cz in ((0.1, 0.15, 0.1), (0.2, 0.12, 0.18), (0.15, 0.2, 0.25)):
        eps[(x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 < 0.03**2] = 0.9
    rho, mu, d = scaled.gas_density, scaled.gas_viscosity, scaled.drag_diameter
    solver = GasSolver3D(grid, rho, mu, scaled.u0, eps=eps)
    law = drag_law_code("gidaspow")
    coefficient = np.vectorize(lambda e, slip: beta(law, e, slip, d, rho, mu))
    faces = face_void_fraction_3d(eps)
    B = tuple(coefficient(faces[c], np.full(faces[c].shape, scaled.u0 / 0.42)) for c in range(3))
    rng = np.random.default_rng(0)
    solver.step(0.5 * solver.max_stable_dt(), eps, B=B)
    timed = Timed(solver.pressure_solver.solve)
    solver.pressure_solver.solve = timed
    iterations, renewed = [], 0
    t0 = time.perf_counter()
    for _ in range(steps):
        eps = np.clip(eps * (1.0 + 1e-3 * rng.standard_normal(grid.shape)), 0.35, 1.0)
        solver.step(0.5 * solver.max_stable_dt(), eps, B=B)
        iterations.append(solver.pressure_solver.iterations)
        renewed += solver.pressure_solver.renewed
    step = (time.perf_counter() - t0) / steps
    return {"grid": list(grid.shape), "cells": int(np.prod(grid.shape)), "gas_step_ms": 1e3 * step,
            "pressure_solve_ms": 1e3 * timed.spent / steps, "cg_iterations_mean": float(np.mean(iterations)),
            "hierarchies_rebuilt": int(renewed)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", choices=("2d", "3d"), default="2d")
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    load = load_average()
    result = (step_2d if args.grid == "2d" else step_3d)(args.steps)
    result.update(steps=args.steps, date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                  load_average_start=load, cpu=platform.processor() or platform.machine(), cores=os.cpu_count())
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
