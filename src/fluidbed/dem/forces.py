"""Force loops: particle-particle contacts over the half pair list, particle-wall contacts, body forces.

The loops call the scalar contact law of :mod:`fluidbed.dem.contact`; they only gather the
geometry of each contact and scatter the result.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .contact import contact_force, contact_law
from .ticks import cycles

__all__ = ["body_force", "body_forces", "elastic_load", "sphere_state", "pair_contact", "pair_forces", "stripe_owners",
           "wall_contacts", "wall_forces"]


@njit(cache=True, inline="always")
def body_force(i, mass, gravity, external_force, external_torque, force, torque):
    """F_i = m_i g + F_ext,i ; T_i = T_ext,i (the gas coupling fills the external arrays) [N, N m]."""
    m = mass[i]
    for a in range(3):
        force[i, a] = m * gravity[a] + external_force[i, a]
        torque[i, a] = external_torque[i, a]


@njit(parallel=True, cache=True, inline="always")
def body_forces(mass, gravity, external_force, external_torque, force, torque):
    """:func:`body_force` for every particle."""
    for i in prange(mass.shape[0]):
        body_force(i, mass, gravity, external_force, external_torque, force, torque)


@njit(cache=True, inline="always")
def sphere_state(i, pos, vel, omega, radius, inv_mass, last_force):
    """(x, y, z, vx, vy, vz, wx, wy, wz, r, 1/m, ax, ay, az) of sphere i, a its acceleration of the last step:
    what :func:`pair_contact` takes for i."""
    inv_i = inv_mass[i]
    return (pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1], vel[i, 2],
            omega[i, 0], omega[i, 1], omega[i, 2], radius[i], inv_i,
            last_force[i, 0] * inv_i, last_force[i, 1] * inv_i, last_force[i, 2] * inv_i)


@njit(cache=True, inline="always")
def pair_contact(xi, yi, zi, vxi, vyi, vzi, wxi, wyi, wzi, ri, inv_i, axi, ayi, azi, j, pos, vel, omega, radius,
                 inv_mass, last_force, hx, hy, hz, law, params, reach, dt):
    """Contact of sphere i (position, velocity, angular velocity, radius, 1/mass, acceleration of the last step
    given) with sphere j; ``last_force`` holds every sphere's total force of the last step;
    ``law`` and ``params`` = (p0, p1, p2, eta_t / eta_n, mu_f, mu_r): the contact law and its constants
    (:func:`fluidbed.dem.contact.contact_force`).

    The pair is in contact when its overlap delta = r_i + r_j - |x_j - x_i| is positive at the end of
    the step, delta + |v_n| dt / 2 > 0 (:mod:`fluidbed.dem.contact`); ``reach`` >= |v_n| dt / 2 for every
    pair (from the fastest particle) lets the pairs farther apart be passed over at once. The contact
    point is the middle of the overlap: the lever arms are r_i - delta/2 and r_j - delta/2, which sum to
    the distance of the centres, so that the pair conserves angular momentum.

    (hx, hy, hz): the pair's stored tangential displacement [m]. Returns (touching, fx, fy, fz, tix, tiy, tiz,
    tjx, tjy, tjz, hx, hy, hz): the force on i [N] (j gets its opposite), the torques on i and on j [N m] and
    the tangential displacement to store (zero when the spheres are not in contact). The caller stores it: a
    function that writes into an array the loop passes it takes a reference to the array (an atomic count) at
    every call, which cost more than the contact itself. Shared by the CPU half-list loop and the GPU full-list
    kernel (the pair seen from j gives exactly the opposite force: every input changes sign exactly).
    """
    dx = pos[j, 0] - xi
    dy = pos[j, 1] - yi
    dz = pos[j, 2] - zi
    rj = radius[j]
    rsum = ri + rj
    dist_sq = dx * dx + dy * dy + dz * dz
    far = rsum + reach
    touching = dist_sq < far * far
    if touching:
        dist = math.sqrt(dist_sq)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        delta = rsum - dist
        vjx = vel[j, 0]
        vjy = vel[j, 1]
        vjz = vel[j, 2]
        vn = (vxi - vjx) * nx + (vyi - vjy) * ny + (vzi - vjz) * nz
        touching = delta + 0.5 * abs(vn) * dt > 0.0
    if not touching:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    arm_i = ri - 0.5 * delta
    arm_j = rj - 0.5 * delta
    wjx = omega[j, 0]
    wjy = omega[j, 1]
    wjz = omega[j, 2]
    # surface velocity of i relative to j at the contact point: v_i - v_j + (a_i w_i + a_j w_j) x n
    wx = arm_i * wxi + arm_j * wjx
    wy = arm_i * wyi + arm_j * wjy
    wz = arm_i * wzi + arm_j * wjz
    vrx = vxi - vjx + (wy * nz - wz * ny)
    vry = vyi - vjy + (wz * nx - wx * nz)
    vrz = vzi - vjz + (wx * ny - wy * nx)
    inv_j = inv_mass[j]
    # the pair's approach acceleration at the last step (fluidbed.dem.contact: the dashpot's velocity)
    an = ((axi - last_force[j, 0] * inv_j) * nx + (ayi - last_force[j, 1] * inv_j) * ny
          + (azi - last_force[j, 2] * inv_j) * nz)
    p0, p1, p2, damping_ratio, friction, rolling_friction = params
    m_eff = 1.0 / (inv_i + inv_j)
    r_eff = ri * rj / rsum if law != 0 else ri  # the linear law does not use it
    i_eff = 0.0
    if rolling_friction > 0.0:  # I = 0.4 m r^2
        i_eff = 0.4 / (1.0 / (ri * ri * inv_i) + 1.0 / (rj * rj * inv_j))
    fx, fy, fz, ftx, fty, ftz, mx, my, mz, hx, hy, hz = contact_force(
        law, p0, p1, p2, damping_ratio, friction, rolling_friction, nx, ny, nz, delta, vrx, vry, vrz, an,
        wxi - wjx, wyi - wjy, wzi - wjz, m_eff, r_eff, i_eff, dt, hx, hy, hz,
    )
    # torques: a n x F_t on each (j's arm is -a_j n, its force -F_t), and the rolling torque +-M
    cx = ny * ftz - nz * fty
    cy = nz * ftx - nx * ftz
    cz = nx * fty - ny * ftx
    return (True, fx, fy, fz, arm_i * cx + mx, arm_i * cy + my, arm_i * cz + mz,
            arm_j * cx - mx, arm_j * cy - my, arm_j * cz - mz, hx, hy, hz)


@njit(cache=True, error_model="numpy")
def _stripe_forces(first, last, pos, vel, omega, radius, inv_mass, row_start, neighbor, last_force, history,
                   law, p0, p1, p2, damping_ratio, friction, rolling_friction, reach, dt, force, torque):
    """Contacts of particles first .. last - 1 with their rows of the half list: each i's sums are kept in
    registers and written once; each partner j receives the opposite force and its own torque. One call per
    stripe: a call takes a reference to each array, an atomic count that costs more than a row's contacts.
    NumPy's error model (a division by zero gives inf or nan, which the run's checks catch, instead of a test
    of every divisor): the K = 16 slice's pair loop 4-7 % faster (BENCHMARKS.md)."""
    params = (p0, p1, p2, damping_ratio, friction, rolling_friction)
    for i in range(first, last):
        xi, yi, zi, vxi, vyi, vzi, wxi, wyi, wzi, ri, inv_i, axi, ayi, azi = sphere_state(
            i, pos, vel, omega, radius, inv_mass, last_force)
        fxi = 0.0
        fyi = 0.0
        fzi = 0.0
        txi = 0.0
        tyi = 0.0
        tzi = 0.0
        for p in range(row_start[i], row_start[i + 1]):
            j = neighbor[p]
            h0 = history[p, 0]
            h1 = history[p, 1]
            h2 = history[p, 2]
            touching, fx, fy, fz, tx, ty, tz, tjx, tjy, tjz, hx, hy, hz = pair_contact(
                xi, yi, zi, vxi, vyi, vzi, wxi, wyi, wzi, ri, inv_i, axi, ayi, azi, j, pos, vel, omega, radius,
                inv_mass, last_force, h0, h1, h2, law, params, reach, dt)
            if touching or h0 != 0.0 or h1 != 0.0 or h2 != 0.0:  # (a history that stays zero is not written)
                history[p, 0] = hx
                history[p, 1] = hy
                history[p, 2] = hz
            if not touching:
                continue
            fxi += fx
            fyi += fy
            fzi += fz
            force[j, 0] -= fx
            force[j, 1] -= fy
            force[j, 2] -= fz
            txi += tx
            tyi += ty
            tzi += tz
            torque[j, 0] += tjx
            torque[j, 1] += tjy
            torque[j, 2] += tjz
        force[i, 0] += fxi
        force[i, 1] += fyi
        force[i, 2] += fzi
        torque[i, 0] += txi
        torque[i, 1] += tyi
        torque[i, 2] += tzi


@njit(cache=True)
def stripe_owners(stripe_cost, colour, n_threads, owner):
    """Share the stripes of one colour (stripe 2 s + ``colour``) among ``n_threads`` threads in contiguous runs
    of about equal cost: stripe s goes to the thread whose share of the colour's total ``stripe_cost`` holds the
    middle of the stripe's own (``owner[stripe]``, 0 .. n_threads - 1). Where the costs are all zero (no counter,
    or the first step) the runs are of equal numbers of stripes."""
    n_this = (stripe_cost.shape[0] - colour + 1) // 2
    total = 0
    for s in range(n_this):
        total += stripe_cost[2 * s + colour]
    before = 0
    for s in range(n_this):
        stripe = 2 * s + colour
        cost = stripe_cost[stripe]
        if total > 0:
            owner[stripe] = min((2 * before + cost) * n_threads // (2 * total), n_threads - 1)
        else:
            owner[stripe] = s * n_threads // n_this
        before += cost


@njit(parallel=True, cache=True, inline="always")
def pair_forces(pos, vel, omega, radius, inv_mass, row_start, neighbor, last_force, history, stripes, stripe_cost,
                n_threads, law, p0, p1, p2, damping_ratio, friction, rolling_friction, reach, dt, force, torque):
    """Add the contact forces and torques of all pairs in the half list to ``force`` and ``torque``.

    ``law`` and (p0, p1, p2): the contact law and its parameters (:func:`fluidbed.dem.contact.contact_law`).
    Stripes of even index run in parallel first, then the odd ones: a stripe only writes its own
    particles and those of the first column of the next stripe, so threads never collide and the
    summation order is the same for any thread count.

    Each of ``n_threads`` threads runs a contiguous run of the colour's stripes, balanced by what each stripe cost
    at the last call (``stripe_cost``, time-stamp counter ticks, (n_stripes,) int64: read, then overwritten;
    :func:`stripe_owners`). The stripes hold equal numbers of particles, but not equal work: in a bubbling bed
    a particle of the loose bottom, above the distributor, cost half what one of the denser bed above it did
    (BENCHMARKS.md). Which thread runs a stripe changes no result.
    """
    n_stripes = stripes.shape[0] - 1
    owner = np.empty(n_stripes, dtype=np.int64)
    for colour in range(2):
        n_this = (n_stripes - colour + 1) // 2
        stripe_owners(stripe_cost, colour, n_threads, owner)
        for t in prange(n_threads):
            for s in range(n_this):
                stripe = 2 * s + colour
                if owner[stripe] != t:
                    continue
                start = cycles()
                _stripe_forces(stripes[stripe], stripes[stripe + 1], pos, vel, omega, radius, inv_mass, row_start,
                               neighbor, last_force, history, law, p0, p1, p2, damping_ratio, friction,
                               rolling_friction, reach, dt, force, torque)
                stripe_cost[stripe] = cycles() - start


@njit(cache=True, inline="always")
def wall_contacts(i, pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                  law, damping_ratio, rolling_friction, dt, wall_history, force, torque):
    """Add the contacts of sphere i with the six planes of the box [0, L] to force[i], torque[i].

    Walls 2a (at 0) and 2a+1 (at L[a]) for axis a; ``wall_params[w]`` holds (p0, p1, p2) of the law for
    wall w (its restitution). A particle touches at most one wall per axis (the box is wider than a
    particle), so the tangential history is kept per particle and axis, ``wall_history[i, a, :]``. The
    wall is a body of infinite mass and radius: m* = m_i, R* = r_i, I* = I_i; the lever arm is r_i - delta
    (the contact point on the wall's plane). In contact as for a pair: delta + |v_n| dt / 2 > 0.
    Shared by the CPU loop and the GPU kernel.
    """
    r = radius[i]
    for a in range(3):
        x = pos[i, a]
        v = vel[i, a]
        reach = 0.5 * abs(v) * dt
        if r - x + reach > 0.0 and wall_active[2 * a]:
            wall = 2 * a
            delta = r - x
            sign = -1.0
        elif x + r - box[a] + reach > 0.0 and wall_active[2 * a + 1]:
            wall = 2 * a + 1
            delta = x + r - box[a]
            sign = 1.0
        else:
            wall_history[i, a, 0] = 0.0
            wall_history[i, a, 1] = 0.0
            wall_history[i, a, 2] = 0.0
            continue
        nx = 0.0
        ny = 0.0
        nz = 0.0
        if a == 0:
            nx = sign
        elif a == 1:
            ny = sign
        else:
            nz = sign
        arm = r - delta
        # surface velocity at the contact point: v_i + w_i x (arm n)
        vrx = vel[i, 0] + arm * (omega[i, 1] * nz - omega[i, 2] * ny)
        vry = vel[i, 1] + arm * (omega[i, 2] * nx - omega[i, 0] * nz)
        vrz = vel[i, 2] + arm * (omega[i, 0] * ny - omega[i, 1] * nx)
        m = mass[i]
        an = sign * last_force[i, a] / m
        fx, fy, fz, ftx, fty, ftz, mx, my, mz, hx, hy, hz = contact_force(
            law, wall_params[wall, 0], wall_params[wall, 1], wall_params[wall, 2], damping_ratio,
            wall_friction[wall], rolling_friction, nx, ny, nz, delta, vrx, vry, vrz, an,
            omega[i, 0], omega[i, 1], omega[i, 2], m, r, 0.4 * m * r * r, dt,
            wall_history[i, a, 0], wall_history[i, a, 1], wall_history[i, a, 2],
        )
        wall_history[i, a, 0] = hx
        wall_history[i, a, 1] = hy
        wall_history[i, a, 2] = hz
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        torque[i, 0] += arm * (ny * ftz - nz * fty) + mx
        torque[i, 1] += arm * (nz * ftx - nx * ftz) + my
        torque[i, 2] += arm * (nx * fty - ny * ftx) + mz


@njit(parallel=True, cache=True)
def wall_forces(pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                law, damping_ratio, rolling_friction, dt, wall_history, force, torque):
    """Contacts of every sphere with the box walls (see :func:`wall_contacts`)."""
    for i in prange(pos.shape[0]):
        wall_contacts(i, pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                      law, damping_ratio, rolling_friction, dt, wall_history, force, torque)


@njit(cache=True)
def elastic_load(law, p0, p1, p2, overlap, radius):
    """Sum of the elastic normal forces F_el(delta_i) of sphere-wall contacts (m* = m_i, R* = r_i) [N];
    ``overlap[i]`` <= 0 where sphere i does not touch."""
    total = 0.0
    for i in range(overlap.shape[0]):
        if overlap[i] > 0.0:
            total += contact_law(law, overlap[i], radius[i], 1.0, p0, p1, p2)[0]
    return total
