"""3-D particle-grid mapping: the 2-D mapping on a one-cell-deep grid, conservation, transpose, linear fields."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluidbed.gas.grid import Grid2D, Grid3D
from fluidbed.gas.void_fraction import (interpolate_cells_to_particles, interpolate_faces_to_particles,
                                        spread_particles_to_faces, void_fraction)
from fluidbed.gas.void_fraction3d import (interpolate_cells_to_particles_3d, interpolate_faces_to_particles_3d,
                                          spread_particles_to_cells_3d, spread_particles_to_faces_3d,
                                          void_fraction_3d)

GRID = Grid3D(5, 4, 6, 0.05, 0.04, 0.09)


def _particles(rng, n, grid):
    return rng.uniform(0.0, 1.0, (n, 3)) * np.array([grid.lx, grid.ly, grid.lz])


def same(a, b):
    """Equal to round-off (the products are taken in another order)."""
    return np.allclose(a, b, rtol=1e-14, atol=1e-15 * np.abs(b).max())


def test_one_cell_deep_grid_maps_as_the_2d_grid():
    rng = np.random.default_rng(0)
    g3, g2 = Grid3D(5, 1, 6, 0.05, 0.01, 0.09), Grid2D(5, 6, 0.05, 0.09, 0.01)
    pos = _particles(rng, 300, g3)
    radius = rng.uniform(1e-3, 2e-3, 300)
    assert same(void_fraction_3d(pos, radius, g3, 0.0)[:, 0], void_fraction(pos, radius, g2, 0.0))
    field = rng.normal(size=g2.shape)
    assert same(interpolate_cells_to_particles_3d(field[:, None], pos, g3), interpolate_cells_to_particles(field, pos, g2))
    u, w = rng.normal(size=(6, 6)), rng.normal(size=(5, 7))
    both = interpolate_faces_to_particles_3d(u[:, None], np.zeros((5, 2, 6)), w[:, None], pos, g3)
    assert same(both[:, [0, 2]], interpolate_faces_to_particles(u, w, pos, g2))
    values = rng.normal(size=(300, 3))
    su, _, sw = spread_particles_to_faces_3d(values, pos, g3)
    su2, sw2 = spread_particles_to_faces(values[:, 0], values[:, 2], pos, g2)
    assert same(su[:, 0], su2) and same(sw[:, 0], sw2)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 200))
def test_spreading_conserves_and_is_the_transpose_of_interpolation(seed, n):
    rng = np.random.default_rng(seed)
    pos = _particles(rng, n, GRID)
    pos[: n // 4] *= 1.2  # some outside the box: their weights fold onto the boundary nodes
    values = rng.normal(size=(n, 3))
    spread = spread_particles_to_faces_3d(values, pos, GRID)
    fields = [rng.normal(size=GRID.face_shape(a)) for a in range(3)]
    at_particles = interpolate_faces_to_particles_3d(*fields, pos, GRID)
    for a in range(3):
        assert spread[a].sum() == pytest.approx(values[:, a].sum(), rel=1e-12, abs=1e-12)
        assert np.sum(spread[a] * fields[a]) == pytest.approx(np.sum(values[:, a] * at_particles[:, a]),
                                                              rel=1e-11, abs=1e-11)
    cells = spread_particles_to_cells_3d(values[:, 0], pos, GRID)
    assert cells.sum() == pytest.approx(values[:, 0].sum(), rel=1e-12, abs=1e-12)


def test_linear_fields_are_interpolated_exactly_and_the_solids_volume_is_kept():
    rng = np.random.default_rng(1)
    pos = _particles(rng, 500, GRID)
    x = [GRID.centres(a) for a in range(3)]
    X, Y, Z = np.meshgrid(*x, indexing="ij")
    field = 2.0 + 3.0 * X - 5.0 * Y + 7.0 * Z
    inside = np.all((pos > np.array(GRID.spacing) / 2) & (pos < np.array([GRID.lx, GRID.ly, GRID.lz])
                                                          - np.array(GRID.spacing) / 2), axis=1)
    exact = 2.0 + 3.0 * pos[:, 0] - 5.0 * pos[:, 1] + 7.0 * pos[:, 2]
    got = interpolate_cells_to_particles_3d(field, pos, GRID)
    assert np.allclose(got[inside], exact[inside], rtol=0, atol=1e-12)
    radius = np.full(500, 1.5e-3)
    eps = void_fraction_3d(pos, radius, GRID, eps_min=0.0)
    assert np.sum((1.0 - eps) * GRID.cell_volume) == pytest.approx(500 * 4 / 3 * np.pi * 1.5e-3**3, rel=1e-12)
    with pytest.raises(ValueError, match="field must have shape"):
        interpolate_cells_to_particles_3d(field[:, :2], pos, GRID)
