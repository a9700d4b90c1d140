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

from ..gas.grid import Grid2D
from ..gas.particle_forces import gas_force, particle_drag_coefficient
from ..gas.void_fraction import _CELLS, _U_FACES, _W_FACES, _linear_weights
from .dem import CudaDEMSystem, device_function, launch

__all__ = ["CudaParticles"]

_weights = device_function(_linear_weights)
_drag_coefficient = device_function(particle_drag_coefficient)
_gas_force = device_function(gas_force)


@cuda.jit(cache=True)
def _k_gather(field, pos, dx, ox, dz, oz, scale_volume, radius, divide, divisor, out, col):
    """out[p, col] = bilinear value of ``field`` (nodes at ((i + ox) dx, (k + oz) dz)) at particle p,
    times pi d^3 / 6 if ``scale_volume``, divided by divisor[p] if ``divide``."""
    p = cuda.grid(1)
    if p >= pos.shape[0]:
        return
    i0, i1, wx0, wx1 = _weights(pos[p, 0] / dx - ox, field.shape[0])
    k0, k1, wz0, wz1 = _weights(pos[p, 2] / dz - oz, field.shape[1])
    value = wx0 * (wz0 * field[i0, k0] + wz1 * field[i0, k1]) + wx1 * (wz0 * field[i1, k0] + wz1 * field[i1, k1])
    if scale_volume:
        r = radius[p]
        value *= 4.0 / 3.0 * math.pi * r * r * r
    if divide:
        value /= divisor[p]
    out[p, col] = value


@cuda.jit(cache=True)
def _k_scatter(values, col, factor, factor_col, pos, dx, ox, dz, oz, out):
    """out += bilinear weights x values[p, col] (x factor[p, factor_col] if factor_col >= 0), by atomics."""
    p = cuda.grid(1)
    if p >= pos.shape[0]:
        return
    v = values[p, col]
    if factor_col >= 0:
        v *= factor[p, factor_col]
    i0, i1, wx0, wx1 = _weights(pos[p, 0] / dx - ox, out.shape[0])
    k0, k1, wz0, wz1 = _weights(pos[p, 2] / dz - oz, out.shape[1])
    cuda.atomic.add(out, (i0, k0), wx0 * wz0 * v)
    cuda.atomic.add(out, (i0, k1), wx0 * wz1 * v)
    cuda.atomic.add(out, (i1, k0), wx1 * wz0 * v)
    cuda.atomic.add(out, (i1, k1), wx1 * wz1 * v)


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


@cuda.jit(cache=True)
def _k_gas_forces(coef, u_p, pressure_force, vel, dt, external_force, impulse):
    i = cuda.grid(1)
    if i < coef.shape[0]:
        _gas_force(i, coef, u_p, pressure_force, vel, dt, external_force, impulse)


class CudaParticles:
    """Per-particle coupling arrays and grid mappings on the GPU, for a :class:`CudaDEMSystem`."""

    def __init__(self, dem: CudaDEMSystem, grid: Grid2D):
        if not isinstance(grid, Grid2D):
            raise ValueError("the GPU's particle side maps onto the 2-D gas grid only (gas.ny = 1): run a 3-D gas "
                             "with device = \"cpu\"")
        self.dem = dem
        self.grid = grid
        self._volume = cuda.device_array((dem.n, 1))
        launch(_k_particle_volume, dem.n, dem.device_array("radius"), self._volume)
        self._unused = cuda.device_array((1, 1))

    def array(self, name: str, shape: tuple[int, ...]):
        return self.dem.attach(name, cuda.to_device(np.zeros(shape)))

    def _scatter(self, values, col, shape, offsets, factor=None, factor_col=-1) -> np.ndarray:
        g = self.grid
        out = cuda.to_device(np.zeros(shape))
        launch(_k_scatter, self.dem.n, values, col, self._unused if factor is None else factor, factor_col,
               self.dem.device_array("pos"), g.dx, offsets[0], g.dz, offsets[1], out)
        return out.copy_to_host()

    def _faces(self):
        g = self.grid
        return (g.nx + 1, g.nz), (g.nx, g.nz + 1)

    def void_fraction(self, eps_min: float) -> np.ndarray:
        """eps = 1 - V_solids / V_cell per cell, clipped to [eps_min, 1] (as fluidbed.gas.void_fraction)."""
        solids = self._scatter(self._volume, 0, self.grid.shape, _CELLS)
        return np.clip(1.0 - solids / self.grid.cell_volume, eps_min, 1.0)

    def _gather(self, field, offsets, out, col, scale_by_volume=False, divide_by=None) -> None:
        g, d = self.grid, self.dem
        launch(_k_gather, d.n, cuda.to_device(np.ascontiguousarray(field, dtype=np.float64)), d.device_array("pos"),
               g.dx, offsets[0], g.dz, offsets[1], scale_by_volume, d.device_array("radius"),
               divide_by is not None, self._volume[:, 0] if divide_by is None else divide_by, out, col)

    def cells_to_particles(self, field: np.ndarray, out) -> None:
        self._gather(field, _CELLS, out.reshape(out.shape[0], 1), 0)

    def faces_to_particles(self, faces, out, scale_by_volume: bool = False, divide_by=None) -> None:
        u, w = faces
        self._gather(u, _U_FACES, out, 0, scale_by_volume, divide_by)
        self._gather(w, _W_FACES, out, 1, scale_by_volume, divide_by)

    def drag_coefficients(self, law, eps_p, u_p, factor, rho_f, mu, out) -> None:
        d = self.dem
        launch(_k_drag_coefficients, d.n, law, eps_p, u_p, d.device_array("vel"), d.device_array("radius"),
               factor, rho_f, mu, out)

    def spread_drag(self, coef):
        shape_u, shape_w = self._faces()
        c = coef.reshape(coef.shape[0], 1)
        vel = self.dem.device_array("vel")
        return ((self._scatter(c, 0, shape_u, _U_FACES), self._scatter(c, 0, shape_w, _W_FACES)),
                (self._scatter(c, 0, shape_u, _U_FACES, vel, 0), self._scatter(c, 0, shape_w, _W_FACES, vel, 2)))

    def spread_impulse(self, impulse):
        shape_u, shape_w = self._faces()
        got_u = self._scatter(impulse, 0, shape_u, _U_FACES)
        got_w = self._scatter(impulse, 2, shape_w, _W_FACES)
        total = cuda.to_device(np.zeros(impulse.shape[1]))
        launch(_k_column_sums, self.dem.n, impulse, total)
        return (got_u, got_w), total.copy_to_host()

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
