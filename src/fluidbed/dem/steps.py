"""The DEM steps between two list rebuilds in one compiled call.

:meth:`fluidbed.dem.system.DEMSystem.step` runs its steps through :func:`dem_steps` (or
:func:`dem_steps_serial`), which calls the kernels of a step (the gas forcing, the body and pair forces, the
wall pass with the kicks and the drift) one after the other in a compiled loop and returns to Python only
when a particle has moved far enough for the neighbour list to be rebuilt, or when the steps are done.
Called from Python instead, each kernel costs the dispatch of its 7-22 arguments and the loop its own
bookkeeping, and each particle loop starts a parallel region (a few µs even on one thread): for a bed of
a few hundred particles that was more than the physics (BENCHMARKS.md, "The DEM steps in one compiled
call").

The kernels (forcing, body forces, pair forces, wall pass) are inlined (``inline="always"``), so that their
particle loops run in parallel in :func:`dem_steps` and in one thread, without a region's start, in
:func:`dem_steps_serial`. Both are compiled with numba's NumPy error model: with the default (Python's)
model every division tests its divisor for zero to raise ZeroDivisionError, and the wall pass compiled
serial that way ran 9 times slower than with the NumPy model (112 against 12 µs for 1 280 particles, one
thread; 18 µs as the parallel kernel it was). The arithmetic and its order are those of the kernels
called one by one: the results are the same to the last bit, on any number of threads.

Where the time goes inside is counted with the processor's time-stamp counter
(:func:`fluidbed.dem.ticks.cycles`; on processors without one it reads 0 and the caller books the whole call
under one part).
"""

from __future__ import annotations

import math

from numba import njit

from ..gas.particle_forces import apply_gas_forces
from .forces import body_forces, pair_forces
from .integrate import walls_kick_drift
from .ticks import cycles

__all__ = ["dem_steps", "dem_steps_serial", "PARTS"]

PARTS = ("external", "pairs", "walls")
"""The parts of a step whose counts :func:`dem_steps` adds up, in the order of its ``counts`` array."""


@njit(cache=True, inline="always")
def _steps(first, n_steps, limit_sq, moved_sq, speed_sq, time, dt, particles, pairs, walls, forcing, counts):
    """:func:`dem_steps`, inlined into its parallel and its serial compilation (a call of 30 or more arguments
    cannot be inlined: the arrays come in four tuples)."""
    (pos, vel, omega, radius, mass, inv_mass, inv_inertia, gravity, force, last_force, torque, external_force,
     external_torque, pos_at_build) = particles
    (row_start, neighbor, history, stripes, stripe_cost, n_threads, law, p0, p1, p2, damping_ratio, friction,
     rolling_friction) = pairs
    box, wall_active, wall_params, wall_friction, wall_history = walls
    forced, coef, u_p, pressure_force, impulse = forcing
    swapped = False
    reach = math.sqrt(speed_sq) * dt
    step = first
    while step < n_steps:
        reach = math.sqrt(speed_sq) * dt
        if step > first and moved_sq > limit_sq:
            break
        t0 = cycles()
        if forced:
            apply_gas_forces(coef, u_p, pressure_force, vel, dt, external_force, impulse)
        t1 = cycles()
        force, last_force = last_force, force
        swapped = not swapped
        body_forces(mass, gravity, external_force, external_torque, force, torque)
        pair_forces(pos, vel, omega, radius, inv_mass, row_start, neighbor, last_force, history, stripes, stripe_cost,
                    n_threads, law, p0, p1, p2, damping_ratio, friction, rolling_friction, reach, dt, force, torque)
        t2 = cycles()
        moved_sq, speed_sq = walls_kick_drift(pos, vel, omega, radius, mass, last_force, box, wall_active,
                                              wall_params, wall_friction, law, damping_ratio, rolling_friction, dt,
                                              wall_history, force, torque, inv_mass, inv_inertia, step < n_steps - 1,
                                              pos_at_build)
        t3 = cycles()
        counts[0] += t1 - t0
        counts[1] += t2 - t1
        counts[2] += t3 - t2
        time += dt
        step += 1
    return step, moved_sq, speed_sq, reach, time, swapped


@njit(cache=True, parallel=True, error_model="numpy")
def dem_steps(first, n_steps, limit_sq, moved_sq, speed_sq, time, dt, particles, pairs, walls, forcing, counts):
    """Steps ``first`` .. ``n_steps`` - 1 of a call of :meth:`DEMSystem.step`, up to the first that needs a list
    rebuild (a particle moved more than sqrt(``limit_sq``) since the build; not checked at step ``first``, which
    the caller checked); the particle loops run in parallel.

    ``particles`` = (pos, vel, omega, radius, mass, 1/mass, 1/inertia, gravity, force, last_force, torque,
    external_force, external_torque, pos_at_build), ``pairs`` = (row_start, neighbor, history, stripes, stripe cost,
    threads, law, p0, p1, p2, damping ratio, friction, rolling friction), ``walls`` = (box, active, params, friction,
    history), ``forcing`` = (forced, coef, u_p, pressure_force, impulse): the arguments of the kernels below.

    Each step: the gas forcing into external_force when ``forced``
    (:func:`fluidbed.gas.particle_forces.apply_gas_forces`), the force buffers swapped (force becomes the step's,
    last_force the last step's), the body and pair forces, and the wall pass that ends the step with its half
    kick and, unless it is the last of the call, gives the next step's half kick and drift (``moved_sq`` and
    ``speed_sq``, the largest squared displacement since the build [m^2] and squared speed [m^2/s^2] after
    it). ``counts`` (3,) gets the counter ticks of each of :data:`PARTS` added
    (:func:`fluidbed.dem.ticks.cycles`).

    Returns (the step reached, moved_sq, speed_sq, the pair reach of its last step [m], the time [s], whether the
    two force buffers ended swapped): the arrays are updated in place, the caller swaps its references to the
    force buffers when told.
    """
    return _steps(first, n_steps, limit_sq, moved_sq, speed_sq, time, dt, particles, pairs, walls, forcing, counts)


@njit(cache=True, error_model="numpy")
def dem_steps_serial(first, n_steps, limit_sq, moved_sq, speed_sq, time, dt, particles, pairs, walls, forcing,
                     counts):
    """:func:`dem_steps` in one thread, without the start of a parallel region for each particle loop (a few µs
    each: for a few hundred particles as much as the loop itself)."""
    return _steps(first, n_steps, limit_sq, moved_sq, speed_sq, time, dt, particles, pairs, walls, forcing, counts)
