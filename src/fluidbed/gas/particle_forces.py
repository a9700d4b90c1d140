"""The gas's forces on one particle, written once for the CPU loops and the GPU kernels (SI units).

- :func:`particle_drag_coefficient`: c_i = β/(1 − ε) V_p of a particle (the paper's eq. 10 without the
  slip), from the drag law of :mod:`fluidbed.gas.drag`;
- :func:`gas_force`: F_i = c_i (u − v_i) − V_p ∇p on a particle and its drag impulse.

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

    u_p (N, 2) is the gas velocity (x, z) at the particle; the slip uses the x and z
    components (the 2-D gas has no y velocity, so the particle's y velocity counts as slip too).
    ``drag_diameter_factor`` = d_drag / d (1 for the paper's law, 1/K for coarse graining).
    Shared by the CPU loop and the GPU kernel.
    """
    sx = u_p[i, 0] - vel[i, 0]
    sy = -vel[i, 1]
    sz = u_p[i, 1] - vel[i, 2]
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

    Force [N], impulse [N s]. The gas has no y velocity: the y drag is -c_i v_y. Shared by both backends.
    """
    c = coef[i]
    fx = c * (u_p[i, 0] - vel[i, 0])
    fy = -c * vel[i, 1]
    fz = c * (u_p[i, 1] - vel[i, 2])
    external_force[i, 0] = fx + pressure_force[i, 0]
    external_force[i, 1] = fy
    external_force[i, 2] = fz + pressure_force[i, 1]
    impulse[i, 0] += fx * dt
    impulse[i, 1] += fy * dt
    impulse[i, 2] += fz * dt


@njit(parallel=True, cache=True)
def apply_gas_forces(coef, u_p, pressure_force, vel, dt, external_force, impulse):
    """:func:`gas_force` for every particle."""
    for i in prange(coef.shape[0]):
        gas_force(i, coef, u_p, pressure_force, vel, dt, external_force, impulse)
