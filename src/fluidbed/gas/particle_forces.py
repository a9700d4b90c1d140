"""The gas's forces on one particle, written once for the CPU loops and the GPU kernels (SI units).

- :func:`particle_drag_coefficient`: c_i = β/(1 − ε) V_p of a particle (the paper's eq. 10 without the
  slip), from the drag law of :mod:`fluidbed.gas.drag`;
- :func:`gas_force`: F_i = c_i (u − v_i) − V_p ∇p on a particle and its drag impulse.

The gas velocity and pressure force at a particle have the components the gas solves: (x, z) of the
2-D gas over a slab, (x, y, z) of the 3-D gas: the functions read which from the arrays' second axis.

A leaf module: the CPU side of the coupling (:mod:`fluidbed.coupling`) and the CUDA side
(:mod:`fluidbed.cuda.coupling`) both compile these functions, neither imports the other.
"""

import math

from numba import njit, prange

from .drag import drag_coefficient_per_volume

__all__ = ["particle_drag_coefficient", "particle_drag_coefficients", "gas_force", "apply_gas_forces"]


@njit(cache=True, inline="always")
def particle_drag_coefficient(i, law_code, eps_p, u_p, vel, radius, drag_diameter_factor, rho_f, mu):
    """c_i = beta(eps, |u - v|, d_drag)/(1 - eps) V_p,i [kg/s] of particle i (paper eq. 10 without the (u - v)).

    u_p is the gas velocity at the particle, (N, 3) of a 3-D gas or (N, 2) (x, z) of a 2-D one
    (the 2-D gas has no y velocity, so the particle's y velocity counts as slip).
    ``drag_diameter_factor`` = d_drag / d (1 for the paper's law, 1/K for coarse graining).
    Shared by the CPU loop and the GPU kernel.
    """
    m = u_p.shape[1]  # 3: (x, y, z); 2: (x, z)
    sx = u_p[i, 0] - vel[i, 0]
    sy = (u_p[i, 1] if m == 3 else 0.0) - vel[i, 1]
    sz = u_p[i, m - 1] - vel[i, 2]
    slip = math.sqrt(sx * sx + sy * sy + sz * sz)
    r = radius[i]
    volume = 4.0 / 3.0 * math.pi * r * r * r
    d_drag = 2.0 * r * drag_diameter_factor
    return drag_coefficient_per_volume(law_code, eps_p[i], slip, d_drag, rho_f, mu) * volume


@njit(parallel=True, cache=True)
def particle_drag_coefficients(law_code, eps_p, u_p, vel, radius, drag_diameter_factor, rho_f, mu, out):
    """:func:`particle_drag_coefficient` of every particle into ``out`` [kg/s]."""
    for i in prange(eps_p.shape[0]):
        out[i] = particle_drag_coefficient(i, law_code, eps_p, u_p, vel, radius, drag_diameter_factor, rho_f, mu)


@njit(cache=True, inline="always")
def gas_force(i, coef, u_p, pressure_force, vel, dt, external_force, impulse):
    """F_i = c_i (u_p - v_i) + F_p,i into ``external_force[i]``; the drag part times dt added to ``impulse[i]``.

    Force [N], impulse [N s]. u_p and the pressure force F_p (N, 3) of a 3-D gas, (N, 2) (x, z) of a 2-D one,
    which has no y velocity and no y pressure gradient: the y drag is then -c_i v_y. Shared by both backends.
    """
    c = coef[i]
    m = u_p.shape[1]  # 3: (x, y, z); 2: (x, z)
    fx = c * (u_p[i, 0] - vel[i, 0])
    fz = c * (u_p[i, m - 1] - vel[i, 2])
    external_force[i, 0] = fx + pressure_force[i, 0]
    external_force[i, 2] = fz + pressure_force[i, m - 1]
    if m == 3:
        fy = c * (u_p[i, 1] - vel[i, 1])
        external_force[i, 1] = fy + pressure_force[i, 1]
    else:
        fy = -c * vel[i, 1]
        external_force[i, 1] = fy
    impulse[i, 0] += fx * dt
    impulse[i, 1] += fy * dt
    impulse[i, 2] += fz * dt


@njit(parallel=True, cache=True, inline="always")
def apply_gas_forces(coef, u_p, pressure_force, vel, dt, external_force, impulse):
    """:func:`gas_force` for every particle."""
    for i in prange(coef.shape[0]):
        gas_force(i, coef, u_p, pressure_force, vel, dt, external_force, impulse)
