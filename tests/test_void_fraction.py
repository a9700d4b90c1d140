"""Particle-grid mapping: volume conservation, lattice void fraction, transpose, exactness."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fluidbed.gas.grid import Grid2D, Grid3D
from fluidbed.gas.void_fraction import (
    CellSmoother,
    interpolate_cells_to_particles,
    interpolate_faces_to_particles,
    particle_volume_to_grid,
    spread_particles_to_cells,
    spread_particles_to_faces,
    void_fraction,
)

GRID = Grid2D(nx=7, nz=11, lx=0.07, lz=0.22, depth=0.01)


def test_grid_geometry():
    g = GRID
    assert g.dx == pytest.approx(0.01) and g.dz == pytest.approx(0.02)
    assert g.cell_volume == pytest.approx(0.01 * 0.02 * 0.01)
    assert g.x_faces[0] == 0 and g.x_faces[-1] == pytest.approx(g.lx) and g.x_faces.shape == (8,)
    assert g.z_centres[0] == pytest.approx(0.01) and g.z_centres.shape == (11,)
    assert np.allclose(np.diff(g.x_faces), g.dx) and np.allclose(g.x_centres, g.x_faces[:-1] + g.dx / 2)
    with pytest.raises(ValueError):
        Grid2D(0, 3, 1.0, 1.0, 0.1)


coordinate = st.floats(0.0, 1.0, allow_nan=False)  # unit interval, ends included (walls)


@st.composite
def particles(draw):
    n = draw(st.integers(1, 60))
    unit = draw(arrays(np.float64, (n, 3), elements=coordinate))
    radius = draw(arrays(np.float64, (n,), elements=st.floats(1e-4, 2e-3)))
    near_wall = draw(st.booleans())
    if near_wall:  # squeeze towards the walls and corners
        unit = np.where(unit < 0.5, unit**4 / 8, 1 - (1 - unit) ** 4 / 8)
    pos = unit * np.array([GRID.lx, GRID.depth, GRID.lz])
    return pos, radius


@settings(max_examples=150, deadline=None)
@given(particles(), st.integers(1, 9))
def test_volume_conserved(sample, nchunks):
    pos, radius = sample
    total = np.sum(4 / 3 * np.pi * radius**3)
    solids = particle_volume_to_grid(pos, radius, GRID, nchunks=nchunks)
    assert solids.shape == GRID.shape and np.all(solids >= 0)
    assert solids.sum() == pytest.approx(total, rel=1e-13)
    eps = void_fraction(pos, radius, GRID, eps_min=0.0)
    assert ((1 - eps) * GRID.cell_volume).sum() == pytest.approx(total, rel=1e-12)


def test_uniform_lattice_gives_analytic_eps():
    # 2 x 2 spheres per cell in (x, z) at the quarter points, one layer across the depth
    g = GRID
    r = 1.5e-3
    xs = (np.arange(2 * g.nx) + 0.5) * g.dx / 2
    zs = (np.arange(2 * g.nz) + 0.5) * g.dz / 2
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    pos = np.column_stack([X.ravel(), np.full(X.size, g.depth / 2), Z.ravel()])
    eps = void_fraction(pos, np.full(X.size, r), g)
    expected = 1 - 4 * (4 / 3 * np.pi * r**3) / g.cell_volume
    assert np.allclose(eps[1:-1, 1:-1], expected, rtol=0, atol=1e-13)
    assert np.allclose(eps, expected, rtol=0, atol=1e-13)  # folding keeps the wall cells right too


def test_clipping():
    g = Grid2D(2, 2, 0.02, 0.02, 0.01)
    pos = np.array([[0.005, 0.005, 0.005]])
    eps = void_fraction(pos, [0.006], g, eps_min=0.3)  # sphere 9.05e-7 m^3 in a 1e-6 m^3 cell: eps 0.095
    assert eps[0, 0] == 0.3 and np.all(eps[1:, :] == 1.0) and eps[0, 1] == 1.0


def _random_particles(rng, n, g, margin=0.01):
    lo = np.array([-margin * g.lx, 0, -margin * g.lz])
    hi = np.array([(1 + margin) * g.lx, g.depth, (1 + margin) * g.lz])
    return lo + rng.random((n, 3)) * (hi - lo)  # a few just outside the domain (clamped)


def test_spread_is_transpose_of_interpolate():
    rng = np.random.default_rng(1)
    g = GRID
    pos = _random_particles(rng, 500, g)
    u = rng.normal(size=(g.nx + 1, g.nz))
    w = rng.normal(size=(g.nx, g.nz + 1))
    ax, az = rng.normal(size=500), rng.normal(size=500)
    su, sw = spread_particles_to_faces(ax, az, pos, g)
    vel = interpolate_faces_to_particles(u, w, pos, g)
    lhs = np.sum(su * u) + np.sum(sw * w)
    rhs = np.sum(ax * vel[:, 0]) + np.sum(az * vel[:, 1])
    assert lhs == pytest.approx(rhs, rel=1e-13, abs=1e-12)
    # each component separately, and the cell-centred pair
    assert np.sum(su * u) == pytest.approx(np.sum(ax * vel[:, 0]), rel=1e-13)
    assert np.sum(sw * w) == pytest.approx(np.sum(az * vel[:, 1]), rel=1e-13)
    f = rng.normal(size=g.shape)
    sc = spread_particles_to_cells(ax, pos, g)
    assert np.sum(sc * f) == pytest.approx(np.sum(ax * interpolate_cells_to_particles(f, pos, g)), rel=1e-13)
    # spreading conserves the total on faces too
    assert su.sum() == pytest.approx(ax.sum(), rel=1e-12) and sw.sum() == pytest.approx(az.sum(), rel=1e-12)


def test_interpolation_reproduces_linear_fields_on_their_own_staggering():
    rng = np.random.default_rng(2)
    g = GRID
    pos = np.column_stack(
        [
            g.dx / 2 + rng.random(300) * (g.lx - g.dx),  # inside all three node sets' hulls
            rng.random(300) * g.depth,
            g.dz / 2 + rng.random(300) * (g.lz - g.dz),
        ]
    )

    def lin(x, z):
        return 0.3 + 2.0 * x - 5.0 * z

    u = lin(g.x_faces[:, None], g.z_centres[None, :])
    w = lin(g.x_centres[:, None], g.z_faces[None, :])
    c = lin(g.x_centres[:, None], g.z_centres[None, :])
    exact = lin(pos[:, 0], pos[:, 2])
    vel = interpolate_faces_to_particles(u, 2 * w, pos, g)
    assert np.allclose(vel[:, 0], exact, rtol=0, atol=1e-13)
    assert np.allclose(vel[:, 1], 2 * exact, rtol=0, atol=1e-13)
    assert np.allclose(interpolate_cells_to_particles(c, pos, g), exact, rtol=0, atol=1e-13)
    # at a u-node the interpolant returns the node value (checks the offsets)
    node = np.array([[g.x_faces[3], 0.0, g.z_centres[4]]])
    assert interpolate_faces_to_particles(u, w, node, g)[0, 0] == pytest.approx(u[3, 4], abs=1e-14)


def test_scatter_independent_of_chunking():
    rng = np.random.default_rng(3)
    g = GRID
    pos = _random_particles(rng, 1000, g)
    v = rng.random(1000)
    a = spread_particles_to_cells(v, pos, g, nchunks=1)
    b = spread_particles_to_cells(v, pos, g, nchunks=13)
    assert np.allclose(a, b, rtol=1e-13, atol=0)


def test_shape_errors():
    g = GRID
    with pytest.raises(ValueError):
        interpolate_faces_to_particles(np.zeros((g.nx, g.nz)), np.zeros((g.nx, g.nz + 1)), np.zeros((1, 3)), g)
    with pytest.raises(ValueError):
        particle_volume_to_grid(np.zeros((3, 2)), np.ones(3), g)


# --- the smoothing of a cell field over a length (gas.smoothing_length) -------------------------------------


def test_smoothing_of_a_point_value_is_the_helmholtz_kernel():
    """(1 - L^2 lap) phi_s = delta on a line: phi_s ~ r^|i| with cosh(-ln r) = 1 + dz^2 / (2 L^2), exactly on
    the cells; its variance tends to the continuum kernel's 2 L^2 as dz / L -> 0."""
    n, dz, length = 801, 1e-3, 6e-3
    line = Grid2D(nx=1, nz=n, lx=0.01, lz=n * dz, depth=0.01)
    field = np.zeros((1, n))
    field[0, n // 2] = 1.0
    smooth = CellSmoother(line, length)(field)[0]
    r = np.exp(-np.arccosh(1.0 + dz**2 / (2 * length**2)))
    centre = smooth[n // 2 - 40 : n // 2 + 41]
    assert centre[1:] / centre[:-1] == pytest.approx(np.where(np.arange(80) < 40, 1 / r, r), rel=1e-9)
    z = (np.arange(n) - n // 2) * dz
    assert smooth.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.sum(smooth * z**2) == pytest.approx(2 * length**2, rel=0.01)


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, (7, 11), elements=st.floats(0.3, 1.0)), st.floats(1e-3, 0.1))
def test_smoothing_keeps_the_total_a_uniform_field_and_the_bounds(field, length):
    smooth = CellSmoother(GRID, length)(field)
    assert smooth.sum() == pytest.approx(field.sum(), rel=1e-12)
    assert smooth.min() >= field.min() - 1e-12 and smooth.max() <= field.max() + 1e-12
    assert CellSmoother(GRID, length)(np.full((7, 11), 0.42)) == pytest.approx(np.full((7, 11), 0.42), rel=1e-12)


def test_smoothing_acts_in_both_directions_with_each_cell_size():
    """A column of solids spreads along x with the x cell size, a row along z with the z cell size."""
    length = 0.015
    smoother = CellSmoother(GRID, length)
    for axis, h in ((0, GRID.dx), (1, GRID.dz)):
        field = np.zeros(GRID.shape)
        field[(3, slice(None)) if axis == 0 else (slice(None), 5)] = 1.0
        smooth = smoother(field)
        profile = smooth[:, 4] if axis == 0 else smooth[2, :]
        # uniform along the line, and across it the discrete kernel's centre over its neighbour
        assert np.ptp(smooth[3, :] if axis == 0 else smooth[:, 5]) == pytest.approx(0.0, abs=1e-12)
        k = 3 if axis == 0 else 5
        e = (length / h) ** 2
        # the middle row of (1 + 2e) phi_k - e (phi_k-1 + phi_k+1) = 1 with the neighbours equal
        assert (1 + 2 * e) * profile[k] - 2 * e * profile[k + 1] == pytest.approx(1.0, rel=1e-9)


def test_smoothing_refuses_a_length_that_is_not_positive_and_a_field_of_another_shape():
    with pytest.raises(ValueError, match="smoothing length 0.0 m: must be > 0"):
        CellSmoother(GRID, 0.0)
    with pytest.raises(ValueError, match="field must have shape"):
        CellSmoother(GRID, 0.01)(np.zeros((7, 10)))


def test_smoothing_on_a_3d_grid_acts_along_each_axis_with_its_cell_size():
    """On a 3-D grid one cell deep the smoother is the 2-D one; on a 3-D grid a plane of solids spreads along
    its normal with that axis's cell size, and the total is kept."""
    length = 0.012
    deep = Grid3D(GRID.nx, 1, GRID.nz, GRID.lx, GRID.depth, GRID.lz)
    field = np.random.default_rng(3).uniform(0.3, 1.0, GRID.shape)
    assert CellSmoother(deep, length)(field[:, None, :])[:, 0, :] == pytest.approx(CellSmoother(GRID, length)(field),
                                                                                   rel=1e-13)
    grid = Grid3D(7, 6, 11, 0.07, 0.09, 0.22)
    smoother = CellSmoother(grid, length)
    for axis, h in enumerate(grid.spacing):
        plane = np.zeros(grid.shape)
        index = [slice(None)] * 3
        index[axis] = 3
        plane[tuple(index)] = 1.0
        smooth = smoother(plane)
        assert np.ptp(smooth[tuple(index)]) == pytest.approx(0.0, abs=1e-12)  # uniform in the plane
        profile = np.moveaxis(smooth, axis, 0)[:, 0, 0]
        e = (length / h) ** 2  # the row of the plane in (1 - L^2 lap): with another axis's h it would not hold
        assert (1 + 2 * e) * profile[3] - e * (profile[2] + profile[4]) == pytest.approx(1.0, rel=1e-9)
        assert smooth.sum() == pytest.approx(plane.sum(), rel=1e-12)
