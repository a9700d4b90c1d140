"""Velocity-Verlet integration of translation and rotation of spheres.

Half kick v += F dt / (2 m), w += T dt / (2 I); drift x += v dt; forces; half kick again
(the scheme of LAMMPS ``nve/sphere``; velocity-dependent forces use the half-step velocity).

:func:`walls_kick_drift` is the end of one step and the start of the next in one pass over the
particles: each sphere's wall contacts, its half kick, and (``drift``) the next step's half kick and
drift. Each of these reads and writes only the sphere's own rows, so the pass gives, bit for bit, what
the separate passes give, and reads the particle arrays from memory once instead of three times.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .forces import wall_contacts

__all__ = ["kick_drift", "kick_one", "kick_drift_one", "walls_kick_drift", "first_invalid"]


@njit(cache=True, inline="always")
def kick_one(i, vel, omega, force, torque, inv_mass, inv_inertia, half_dt):
    """Particle i: v += F dt/(2m); w += T dt/(2I) [m/s, rad/s]."""
    a = half_dt * inv_mass[i]
    b = half_dt * inv_inertia[i]
    for k in range(3):
        vel[i, k] += a * force[i, k]
        omega[i, k] += b * torque[i, k]


@njit(cache=True, inline="always")
def kick_drift_one(i, pos, vel, omega, force, torque, inv_mass, inv_inertia, half_dt, dt, pos_at_build):
    """Particle i: half kick, then drift x += v dt; returns its squared displacement since the list build
    [m^2] and its squared speed after the kick [m^2/s^2]."""
    a = half_dt * inv_mass[i]
    b = half_dt * inv_inertia[i]
    d_sq = 0.0
    v_sq = 0.0
    for k in range(3):
        vel[i, k] += a * force[i, k]
        omega[i, k] += b * torque[i, k]
        v = vel[i, k]
        pos[i, k] += dt * v
        v_sq += v * v
        d = pos[i, k] - pos_at_build[i, k]
        d_sq += d * d
    return d_sq, v_sq


@njit(parallel=True, cache=True)
def kick_drift(pos, vel, omega, force, torque, inv_mass, inv_inertia, half_dt, dt, pos_at_build):
    """:func:`kick_drift_one` for every particle; returns the largest squared displacement [m^2] and the
    largest squared speed [m^2/s^2]."""
    max_sq = 0.0
    max_vsq = 0.0
    for i in prange(pos.shape[0]):
        d_sq, v_sq = kick_drift_one(i, pos, vel, omega, force, torque, inv_mass, inv_inertia, half_dt, dt,
                                    pos_at_build)
        max_sq = max(max_sq, d_sq)
        max_vsq = max(max_vsq, v_sq)
    return max_sq, max_vsq


@njit(parallel=True, cache=True, inline="always")
def walls_kick_drift(pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                     law, damping_ratio, rolling_friction, dt, wall_history, force, torque, inv_mass, inv_inertia,
                     drift, pos_at_build):
    """For every sphere: its wall contacts (:func:`fluidbed.dem.forces.wall_contacts`, added to ``force`` and
    ``torque``), the half kick that ends the step, and with ``drift`` the next step's half kick and drift;
    returns (as :func:`kick_drift`) the largest squared displacement since the list build [m^2] and the largest
    squared speed [m^2/s^2] after the next step's kick (0 without ``drift``)."""
    half_dt = 0.5 * dt
    max_sq = 0.0
    max_vsq = 0.0
    for i in prange(pos.shape[0]):
        wall_contacts(i, pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                      law, damping_ratio, rolling_friction, dt, wall_history, force, torque)
        kick_one(i, vel, omega, force, torque, inv_mass, inv_inertia, half_dt)
        d_sq = 0.0
        v_sq = 0.0
        if drift:
            d_sq, v_sq = kick_drift_one(i, pos, vel, omega, force, torque, inv_mass, inv_inertia, half_dt, dt,
                                        pos_at_build)
        max_sq = max(max_sq, d_sq)
        max_vsq = max(max_vsq, v_sq)
    return max_sq, max_vsq


@njit(cache=True)
def first_invalid(pos, vel, box):
    """(row of the first particle with a non-finite position or velocity, row of the first one outside the
    box [0, L]); N where there is none (N the particle count). One pass, no temporaries."""
    n = pos.shape[0]
    non_finite = n
    outside = n
    for i in range(n):
        for a in range(3):
            x = pos[i, a]
            if not (math.isfinite(x) and math.isfinite(vel[i, a])):
                return i, outside
            if outside == n and (x < 0.0 or x > box[a]):
                outside = i
    return non_finite, outside
