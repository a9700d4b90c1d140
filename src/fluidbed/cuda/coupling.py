"""The particle side of the CFD-DEM coupling on the GPU: :class:`CudaParticles`.

The same interface as :class:`fluidbed.coupling.CpuParticles`: per-particle arrays stay on the
GPU; grid fields (void fraction, drag sums, face velocities, pressure gradient) cross the bus
once per gas step — a few thousand cells, against the particles' hundreds of thousands.
Interpolation uses the CPU's cloud-in-cell weights (:func:`fluidbed.gas.void_fraction._linear_weights`);
spreading adds them with atomics, so its sums agree with the CPU's to round-off (the order of
the additions differs). Drag and the gas force on a particle are the shared functions
:func:`fluidbed.gas.particle_forces.particle_drag_coefficient` and
:func:`fluidbed.gas.particle_forces.gas_force`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import cuda

from ..gas.grid import Grid2D, Grid3D
from ..gas.particle_forces import particle_drag_coefficient
from ..gas.void_fraction import _linear_weights
from .dem import CudaDEMSystem, _k_gas_forces, device_function, launch

__all__ = ["CudaParticles"]

_weights = device_function(_linear_weights)
_drag_coefficient = device_function(particle_drag_coefficient)


@cuda.jit(cache=True)
def _k_gather(field, pos, spacing, offset, scale_volume, radius, divide, divisor, out, col):
    """out[p, col] = trilinear value of ``field`` (nodes at ((i + o_x) dx, (j + o_y) dy, (k + o_z) dz)) at
    particle p, times pi d^3 / 6 if ``scale_volume``, divided by divisor[p] if ``divide``."""
    p = cuda.grid(1)
    if p >= pos.shape[0]:
        return
    i0, i1, wx0, wx1 = _weights(pos[p, 0] / spacing[0] - offset[0], field.shape[0])
    j0, j1, wy0, wy1 = _weights(pos[p, 1] / spacing[1] - offset[1], field.shape[1])
    k0, k1, wz0, wz1 = _weights(pos[p, 2] / spacing[2] - offset[2], field.shape[2])
    value = (wx0 * (wy0 * (wz0 * field[i0, j0, k0] + wz1 * field[i0, j0, k1])
                    + wy1 * (wz0 * field[i0, j1, k0] + wz1 * field[i0, j1, k1]))
             + wx1 * (wy0 * (wz0 * field[i1, j0, k0] + wz1 * field[i1, j0, k1])
                      + wy1 * (wz0 * field[i1, j1, k0] + wz1 * field[i1, j1, k1])))
    if scale_volume:
        r = radius[p]
        value *= 4.0 / 3.0 * math.pi * r * r * r
    if divide:
        value /= divisor[p]
    out[p, col] = value


@cuda.jit(cache=True)
def _k_scatter(values, col, factor, factor_col, pos, spacing, offset, out):
    """out += trilinear weights x values[p, col] (x factor[p, factor_col] if factor_col >= 0), by atomics."""
    p = cuda.grid(1)
    if p >= pos.shape[0]:
        return
    v = values[p, col]
    if factor_col >= 0:
        v *= factor[p, factor_col]
    i0, i1, wx0, wx1 = _weights(pos[p, 0] / spacing[0] - offset[0], out.shape[0])
    j0, j1, wy0, wy1 = _weights(pos[p, 1] / spacing[1] - offset[1], out.shape[1])
    k0, k1, wz0, wz1 = _weights(pos[p, 2] / spacing[2] - offset[2], out.shape[2])
    for i, wx in ((i0, wx0), (i1, wx1)):
        for j, wy in ((j0, wy0), (j1, wy1)):
            w = wx * wy * v
            if w != 0.0:
                cuda.atomic.add(out, (i, j, k0), w * wz0)
                cuda.atomic.add(out, (i, j, k1), w * wz1)


@cuda.jit(cache=True)
def _k_column_sums(values, out):
    """out[c] += sum over particles of values[p, c], by atomics."""
    p = cuda.grid(1)
    if p < values.shape[0]:
        for c in range(values.shape[1]):
            cuda.atomic.add(out, c, values[p, c])


@cuda.jit(cache=True)
def _k_particle_volume(radius, out):
    p = cuda.grid(1)
    if p < radius.shape[0]:
        r = radius[p]
        out[p, 0] = 4.0 / 3.0 * math.pi * r * r * r


@cuda.jit(cache=True)
def _k_drag_coefficients(law_code, eps_p, u_p, vel, radius, factor, rho_f, mu, out):
    i = cuda.grid(1)
    if i < out.shape[0]:
        out[i] = _drag_coefficient(i, law_code, eps_p, u_p, vel, radius, factor, rho_f, mu)


def _node_sets(grid: Grid2D | Grid3D):
    """The grid as the kernels see it, always three axes (a 2-D grid is one cell deep, over its slab's depth):
    (spacing (dx, dy, dz), the cells' (shape, offsets), and per velocity component the faces' (shape, offsets))."""
    if isinstance(grid, Grid3D):
        cells = (grid.shape, (0.5, 0.5, 0.5))
        faces = [(grid.face_shape(a), tuple(0.0 if b == a else 0.5 for b in range(3))) for a in range(3)]
        return grid.spacing, cells, faces
    u, w = (_one_deep(shape) for shape in grid.face_shapes)
    return ((grid.dx, grid.depth, grid.dz), (_one_deep(grid.shape), (0.5, 0.5, 0.5)),
            [(u, (0.0, 0.5, 0.5)), (w, (0.5, 0.5, 0.0))])


def _one_deep(shape: tuple[int, int]) -> tuple[int, int, int]:
    """A 2-D (x, z) array's shape as that of a grid one cell deep."""
    return (shape[0], 1, shape[1])


class CudaParticles:
    """Per-particle coupling arrays and grid mappings on the GPU, for a :class:`CudaDEMSystem`: trilinear cloud in
    cell, on a 3-D grid or on a 2-D one as a grid one cell deep (whose mappings are the bilinear ones exactly)."""

    def __init__(self, dem: CudaDEMSystem, grid: Grid2D | Grid3D):
        self.dem = dem
        self.grid = grid
        self._volume = cuda.device_array((dem.n, 1))
        launch(_k_particle_volume, dem.n, dem.device_array("radius"), self._volume)
        self._unused = cuda.device_array((1, 1))

    def array(self, name: str, shape: tuple[int, ...]):
        return self.dem.attach(name, cuda.to_device(np.zeros(shape)))

    def _scatter(self, values, col, nodes, shape, factor=None, factor_col=-1) -> np.ndarray:
        """Sum over the particles of the weights x values[:, col] onto ``nodes`` ((shape, offsets)), returned in
        ``shape`` (the grid's own)."""
        spacing = _node_sets(self.grid)[0]
        out = cuda.to_device(np.zeros(nodes[0]))
        launch(_k_scatter, self.dem.n, values, col, self._unused if factor is None else factor, factor_col,
               self.dem.device_array("pos"), np.array(spacing), np.array(nodes[1]), out)
        return out.copy_to_host().reshape(shape)

    def void_fraction(self, eps_min: float) -> np.ndarray:
        """eps = 1 - V_solids / V_cell per cell, clipped to [eps_min, 1] (as fluidbed.gas.mapping)."""
        _, cells, _ = _node_sets(self.grid)
        solids = self._scatter(self._volume, 0, cells, self.grid.shape)
        return np.clip(1.0 - solids / self.grid.cell_volume, eps_min, 1.0)

    def _gather(self, field, nodes, out, col, scale_by_volume=False, divide_by=None) -> None:
        d = self.dem
        spacing = _node_sets(self.grid)[0]
        values = np.ascontiguousarray(field, dtype=np.float64).reshape(nodes[0])
        launch(_k_gather, d.n, cuda.to_device(values), d.device_array("pos"), np.array(spacing), np.array(nodes[1]),
               scale_by_volume, d.device_array("radius"), divide_by is not None,
               self._volume[:, 0] if divide_by is None else divide_by, out, col)

    def cells_to_particles(self, field: np.ndarray, out) -> None:
        self._gather(field, _node_sets(self.grid)[1], out.reshape(out.shape[0], 1), 0)

    def faces_to_particles(self, faces, out, scale_by_volume: bool = False, divide_by=None) -> None:
        for col, (field, nodes) in enumerate(zip(faces, _node_sets(self.grid)[2])):
            self._gather(field, nodes, out, col, scale_by_volume, divide_by)

    def drag_coefficients(self, law, eps_p, u_p, factor, rho_f, mu, out) -> None:
        d = self.dem
        launch(_k_drag_coefficients, d.n, law, eps_p, u_p, d.device_array("vel"), d.device_array("radius"),
               factor, rho_f, mu, out)

    def spread_drag(self, coef):
        c = coef.reshape(coef.shape[0], 1)
        vel = self.dem.device_array("vel")
        faces = list(zip(_node_sets(self.grid)[2], self.grid.face_shapes, self.grid.axes))
        return (tuple(self._scatter(c, 0, nodes, shape) for nodes, shape, _ in faces),
                tuple(self._scatter(c, 0, nodes, shape, vel, axis) for nodes, shape, axis in faces))

    def spread_impulse(self, impulse):
        faces = zip(_node_sets(self.grid)[2], self.grid.face_shapes, self.grid.axes)
        got = tuple(self._scatter(impulse, axis, nodes, shape) for nodes, shape, axis in faces)
        total = cuda.to_device(np.zeros(impulse.shape[1]))
        launch(_k_column_sums, self.dem.n, impulse, total)
        return got, total.copy_to_host()

    def zero(self, array) -> None:
        array.copy_to_device(np.zeros(array.shape))

    def to_host(self, array) -> np.ndarray:
        """A NumPy copy of a per-particle device array."""
        return array.copy_to_host()

    def set(self, array, values) -> None:
        """Fill a per-particle device array with ``values`` (a NumPy array of its shape)."""
        array.copy_to_device(np.ascontiguousarray(values, dtype=np.float64))

    def gas_forces(self, coef, u_p, pressure_force, impulse) -> None:
        d = self.dem
        launch(_k_gas_forces, d.n, coef, u_p, pressure_force, d.device_array("vel"), d.dt,
               d.device_array("external_force"), impulse)
        d.touched("external_force")
