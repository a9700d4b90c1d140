"""3-D gas solver: the 2-D solver on a one-cell-deep slab, continuity, x-y symmetry, laminar square-duct
flow against the series solution, and a packed bed of two columns against Ergun."""

import numpy as np
import pytest
from scipy.optimize import brentq

from fluidbed.correlations import ergun_pressure_gradient
from fluidbed.gas.drag import beta, drag_law_code
from fluidbed.gas.grid import Grid2D, Grid3D
from fluidbed.gas.pressure import AMGPressureSolver, pressure_matrix, pressure_matrix_3d
from fluidbed.gas.solver import GasSolver, GasSolverDivergence
from fluidbed.gas.solver3d import GasSolver3D, face_void_fraction_3d

RHO, MU = 1.2, 1.8e-5


def continuity_residual(solver, eps_old, dt):
    """Independent recomputation of deps/dt + div(eps_f u) per cell [1/s], and its scale."""
    faces = face_void_fraction_3d(solver.eps)
    fluxes = [f * q for f, q in zip(faces, (solver.u, solver.v, solver.w))]
    deps = (solver.eps - eps_old) / dt
    div = sum(np.diff(f, axis=c) / solver.grid.spacing[c] for c, f in enumerate(fluxes))
    scale = sum(np.abs(f).max() / solver.grid.spacing[c] for c, f in enumerate(fluxes)) + np.abs(deps).max()
    return div + deps, scale


def test_one_cell_deep_slab_with_free_slip_front_and_back_is_the_2d_solver():
    rng = np.random.default_rng(0)
    nx, nz = 6, 10
    eps0 = rng.uniform(0.5, 1.0, (nx, nz))
    s2 = GasSolver(Grid2D(nx, nz, 0.06, 0.1, 0.01), RHO, MU, 0.3, jets=[(0.02, 0.04, 0.6)], eps=eps0, rtol=1e-10)
    s3 = GasSolver3D(Grid3D(nx, 1, nz, 0.06, 0.01, 0.1), RHO, MU, 0.3, jets=[(0.02, 0.04, 0.6)],
                     eps=eps0[:, None, :], front_back_walls="free_slip", rtol=1e-10)
    for _ in range(15):
        assert s3.max_stable_dt() == pytest.approx(s2.max_stable_dt(), rel=1e-12)
        dt = 0.5 * s2.max_stable_dt()
        eps = np.clip(eps0 + rng.normal(0, 0.02, eps0.shape), 0.4, 1.0)
        B_u, B_w = rng.uniform(0, 50, (nx + 1, nz)), rng.uniform(0, 50, (nx, nz + 1))
        BV_u, BV_w = rng.normal(0, 5, (nx + 1, nz)), rng.normal(0, 5, (nx, nz + 1))
        s2.step(dt, eps, B=(B_u, B_w), BV=(BV_u, BV_w))
        s3.step(dt, eps[:, None, :], B=(B_u[:, None], None, B_w[:, None]), BV=(BV_u[:, None], None, BV_w[:, None]))
    assert np.abs(s3.u[:, 0] - s2.u).max() <= 1e-9 * np.abs(s2.u).max()
    assert np.abs(s3.w[:, 0] - s2.w).max() <= 1e-9 * np.abs(s2.w).max()
    assert np.abs(s3.p[:, 0] - s2.p).max() <= 1e-9 * np.abs(s2.p).max()
    assert np.all(s3.v == 0.0)
    assert s3.pressure_drop() == pytest.approx(s2.pressure_drop(), rel=1e-9)


def test_pressure_matrix_of_a_one_cell_deep_slab_is_the_2d_matrix_and_amg_meets_its_tolerance():
    rng = np.random.default_rng(1)
    nx, nz = 5, 7
    k_u, k_w = rng.uniform(0.1, 1.0, (nx + 1, nz)), rng.uniform(0.1, 1.0, (nx, nz + 1))
    m2 = pressure_matrix(k_u, k_w, 0.01, 0.02)
    m3 = pressure_matrix_3d(k_u[:, None], np.zeros((nx, 2, nz)), k_w[:, None], (0.01, 0.03, 0.02))
    assert abs(m3 - m2).max() <= 1e-14 * abs(m2).max()  # (the diagonal summed in another order)
    k = [rng.uniform(0.1, 1.0, Grid3D(6, 5, 8, 1, 1, 1).face_shape(c)) for c in range(3)]
    b = rng.normal(size=(6, 5, 8))
    solver = AMGPressureSolver()
    x = solver.solve(*k, b, (0.1, 0.2, 0.125), atol=1e-10)
    assert np.linalg.norm(b.ravel() - pressure_matrix_3d(*k, (0.1, 0.2, 0.125)) @ x.ravel()) <= 1e-10
    assert solver.renewed
    solver.solve(*k, b * 1.01, (0.1, 0.2, 0.125), atol=1e-10)  # a nearby system: the kept hierarchy serves
    assert not solver.renewed
    # its state restores the same solve, bit for bit; so does a state saved before the solver took a plate
    # (one right-hand side's start, flat, and no bottom term)
    state = solver.state_dict()
    older = dict(state, last=state["last"][0])
    del older["setup_bottom"]
    again = solver.solve(*k, b * 1.02, (0.1, 0.2, 0.125), atol=1e-10)
    for saved in (state, older):
        restored = AMGPressureSolver()
        restored.load_state_dict(saved, (0.1, 0.2, 0.125))
        assert np.array_equal(restored.solve(*k, b * 1.02, (0.1, 0.2, 0.125), atol=1e-10), again)


def _random_box(rng, walls):
    g = Grid3D(5, 4, 8, 0.05, 0.04, 0.08)
    return g, GasSolver3D(g, RHO, MU, 0.3, side_walls=walls, front_back_walls=walls,
                          eps=rng.uniform(0.45, 1.0, g.shape))


@pytest.mark.parametrize("walls", ["no_slip", "free_slip"])
def test_continuity_holds_to_the_tolerance_as_the_void_fraction_changes(walls):
    rng = np.random.default_rng(2)
    g, s = _random_box(rng, walls)
    for _ in range(10):
        eps_old = s.eps.copy()
        dt = 0.5 * s.max_stable_dt()
        eps = np.clip(eps_old + rng.normal(0, 0.01, g.shape), 0.4, 1.0)
        B = tuple(rng.uniform(0, 100, g.face_shape(c)) for c in range(3))
        reported = s.step(dt, eps, B=B)
        residual, scale = continuity_residual(s, eps_old, dt)
        assert reported <= 1e-8
        assert np.abs(residual).max() <= 1e-8 * scale
    assert s.outflow() == pytest.approx(s.inflow() - np.sum(s.eps - eps_old) * g.cell_volume / dt, rel=1e-6)


def test_swapping_x_and_y_swaps_u_and_v():
    rng = np.random.default_rng(3)
    g = Grid3D(5, 5, 8, 0.05, 0.05, 0.08)
    eps0 = rng.uniform(0.45, 1.0, g.shape)
    a = GasSolver3D(g, RHO, MU, 0.3, eps=eps0, rtol=1e-11)
    b = GasSolver3D(g, RHO, MU, 0.3, eps=eps0.transpose(1, 0, 2), rtol=1e-11)
    for _ in range(8):
        eps = np.clip(eps0 + rng.normal(0, 0.01, g.shape), 0.4, 1.0)
        dt = 0.5 * a.max_stable_dt()
        assert b.max_stable_dt() == pytest.approx(dt / 0.5, rel=1e-12)
        a.step(dt, eps)
        b.step(dt, eps.transpose(1, 0, 2))
    assert np.abs(b.v - a.u.transpose(1, 0, 2)).max() <= 1e-8 * np.abs(a.u).max()
    assert np.abs(b.w - a.w.transpose(1, 0, 2)).max() <= 1e-8 * np.abs(a.w).max()
    assert np.abs(b.p - a.p.transpose(1, 0, 2)).max() <= 1e-8 * np.abs(a.p).max()


def _duct_pressure_gradient(cells):
    """Steady laminar flow up a square duct of side 2a with no-slip walls: (-dp/dz) a^2 / (mu w_mean)."""
    a, nz, mu, w_mean = 0.005, 12, 1.0e-3, 0.01
    g = Grid3D(cells, cells, nz, 2 * a, 2 * a, 0.03)
    s = GasSolver3D(g, 1.0, mu, w_mean, g=0.0)
    for _ in range(5000):
        w_old = s.w.copy()
        s.step(0.9 * s.max_stable_dt(), s.eps)
        if np.abs(s.w - w_old).max() < 1e-7 * w_mean:
            break
    else:
        raise AssertionError("the duct flow did not become steady")
    developed = s.p[:, :, nz // 3: 2 * nz // 3]
    gradient = -np.mean(np.diff(developed, axis=2)) / g.spacing[2]
    return gradient * a**2 / (mu * w_mean)


def test_square_duct_pressure_gradient_converges_to_the_series_solution():
    # fully developed laminar flow in a square duct (Shah & London 1978; White, Viscous Fluid Flow, 3-3):
    # w_mean = (a^2 G / 3 mu) [1 - (192 / pi^5) sum_{n odd} tanh(n pi / 2) / n^5]
    n = np.arange(1, 200, 2)
    exact = 1.0 / ((1.0 - 192.0 / np.pi**5 * np.sum(np.tanh(n * np.pi / 2) / n**5)) / 3.0)  # 7.1136
    coarse, fine = _duct_pressure_gradient(8), _duct_pressure_gradient(12)
    assert 0.90 < coarse / exact < fine / exact < 1.0  # the wall shear under-resolved, less so when finer
    extrapolated = (12**2 * fine - 8**2 * coarse) / (12**2 - 8**2)  # second order in the cell size
    assert extrapolated == pytest.approx(exact, rel=0.01)


def test_packed_bed_of_two_columns_splits_the_flow_as_ergun_says():
    """Two side-by-side packed columns (eps 0.4 and 0.5) under one inflow: the gas divides so that both
    columns have the same pressure gradient, which Ergun's equation gives for each at its own velocity."""
    d, u0 = 0.5e-3, 0.2
    law = drag_law_code("gidaspow")  # Ergun's equation below eps = 0.8
    g = Grid3D(8, 3, 24, 0.04, 0.015, 0.12)
    eps = np.where(g.centres(0)[:, None, None] < 0.02, 0.4, 0.5) * np.ones(g.shape)
    s = GasSolver3D(g, RHO, MU, u0, side_walls="free_slip", front_back_walls="free_slip", eps=eps, g=0.0)
    faces = face_void_fraction_3d(eps)
    coefficient = np.vectorize(lambda e, slip: beta(law, e, slip, d, RHO, MU))
    for _ in range(400):
        B = tuple(coefficient(faces[c], np.abs(q)) for c, q in enumerate((s.u, s.v, s.w)))
        w_old = s.w.copy()
        s.step(min(5.0 * s.max_stable_dt(), 1e-3), eps, B=B)
        if np.abs(s.w - w_old).max() < 1e-9:
            break
    else:
        raise AssertionError("the packed bed did not become steady")
    # the split: same Ergun gradient in both columns, half the width each
    u_dense = brentq(lambda u: ergun_pressure_gradient(u, 0.4, d, RHO, MU)
                     - ergun_pressure_gradient(2 * u0 - u, 0.5, d, RHO, MU), 0.0, 2 * u0)
    gradient = ergun_pressure_gradient(u_dense, 0.4, d, RHO, MU)
    rows = slice(8, 16)
    measured = -np.mean(np.diff(s.p[:, :, rows], axis=2)) / g.spacing[2]
    assert measured == pytest.approx(gradient, rel=0.01)
    superficial = faces[2] * s.w
    assert superficial[1, :, 12].mean() == pytest.approx(u_dense, rel=0.02)
    assert superficial[-2, :, 12].mean() == pytest.approx(2 * u0 - u_dense, rel=0.02)
    assert u_dense < 0.8 * u0  # the dense column takes visibly less: the test can tell a wrong split


@pytest.mark.parametrize("plate_share", [0.05, 3.0])
def test_a_plate_under_a_plenum_shares_the_flow_between_two_columns_as_their_resistance_says(plate_share):
    """The 2-D solver's plate test (test_gas_solver.py) in 3-D, two cells deep: two packed columns (eps 0.4 and
    0.5) kept apart by a baffle on one porous plate take the flows F at which the plate's R F and their
    Ergun drop add up to one plenum pressure, 2 U0 together."""
    d, u0 = 0.5e-3, 0.2
    law = drag_law_code("gidaspow")
    g = Grid3D(8, 2, 24, 0.04, 0.01, 0.12)
    eps = np.where(g.centres(0)[:, None, None] < 0.02, 0.4, 0.5) * np.ones(g.shape)
    R = plate_share * ergun_pressure_gradient(u0, 0.45, d, RHO, MU) * g.lz / u0
    s = GasSolver3D(g, RHO, MU, u0, distributor_resistance=R, side_walls="free_slip", front_back_walls="free_slip",
                    eps=eps, g=0.0)
    faces = face_void_fraction_3d(eps)
    coefficient = np.vectorize(lambda e, slip: beta(law, e, slip, d, RHO, MU))
    for _ in range(80):
        B = [coefficient(faces[c], np.abs(q)) for c, q in enumerate((s.u, s.v, s.w))]
        B[0][4] = 1e12  # the baffle
        B[2][:, :, 0] *= 0.5  # the half cell above the plate, per full cell volume
        w_old = s.w.copy()
        s.step(1e-3, eps, B=tuple(B))
        if np.abs(s.w - w_old).max() < 1e-9:
            break
    else:
        raise AssertionError("the packed bed did not become steady")
    flow = faces[2][:, :, 0] * s.w[:, :, 0]
    assert flow.mean() == pytest.approx(u0, rel=1e-8)
    dense = brentq(lambda f: R * f + ergun_pressure_gradient(f, 0.4, d, RHO, MU) * g.lz
                   - R * (2 * u0 - f) - ergun_pressure_gradient(2 * u0 - f, 0.5, d, RHO, MU) * g.lz, 0, 2 * u0)
    assert flow[:4] == pytest.approx(dense, rel=1e-4)
    assert flow[4:] == pytest.approx(2 * u0 - dense, rel=1e-4)
    assert s.plenum_pressure == pytest.approx(R * dense + ergun_pressure_gradient(dense, 0.4, d, RHO, MU) * g.lz,
                                              rel=1e-4)


def test_bad_input_is_named():
    g = Grid3D(3, 3, 4, 0.03, 0.03, 0.04)
    with pytest.raises(ValueError, match="front_back_walls"):
        GasSolver3D(g, RHO, MU, 0.3, front_back_walls="sticky")
    with pytest.raises(ValueError, match="eps must have shape"):
        GasSolver3D(g, RHO, MU, 0.3, eps=np.ones((3, 4)))
    s = GasSolver3D(g, RHO, MU, 0.3)
    with pytest.raises(ValueError, match="B_v must have shape"):
        s.step(1e-3, s.eps, B=(None, np.ones((3, 3, 4)), None))
    with pytest.raises(ValueError, match=">= 0"):
        s.step(1e-3, s.eps, B=(None, None, -np.ones(g.face_shape(2))))
    bad = s.eps.copy()
    with pytest.raises(GasSolverDivergence):
        s.step(1e-3, bad, BV=(None, None, np.full(g.face_shape(2), np.nan)))
