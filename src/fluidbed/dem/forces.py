"""Force loops: particle-particle contacts over the half pair list, particle-wall contacts, body forces.

The loops call the scalar contact law of :mod:`fluidbed.dem.contact`; they only gather the
geometry of each contact and scatter the result.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .contact import contact_force

__all__ = ["body_force", "body_forces", "sphere_state", "pair_contact", "pair_forces", "wall_contacts", "wall_forces"]


@njit(cache=True, inline="always")
def body_force(i, mass, gravity, external_force, external_torque, force, torque):
    """F_i = m_i g + F_ext,i ; T_i = T_ext,i (the gas coupling fills the external arrays) [N, N m]."""
    m = mass[i]
    for a in range(3):
        force[i, a] = m * gravity[a] + external_force[i, a]
        torque[i, a] = external_torque[i, a]


@njit(parallel=True, cache=True)
def body_forces(mass, gravity, external_force, external_torque, force, torque):
    """:func:`body_force` for every particle."""
    for i in prange(mass.shape[0]):
        body_force(i, mass, gravity, external_force, external_torque, force, torque)


@njit(cache=True, inline="always")
def sphere_state(i, pos, vel, omega, radius):
    """(x, y, z, vx, vy, vz, r wx, r wy, r wz, r) of sphere i: what :func:`pair_contact` takes for i."""
    r = radius[i]
    return (pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1], vel[i, 2],
            r * omega[i, 0], r * omega[i, 1], r * omega[i, 2], r)


@njit(cache=True, inline="always")
def pair_contact(xi, yi, zi, vxi, vyi, vzi, oxi, oyi, ozi, ri, mi, j, p, pos, vel, omega, radius, mass, history,
                 kn, kt, alpha_n, eta_uniform, damping_ratio, friction, dt):
    """Contact of sphere i (position, velocity, r_i w_i, radius, mass given) with sphere j, history row p.

    Returns (touching, fx, fy, fz, tx, ty, tz): the force on i [N] and n x F_t [N] (the torque on
    i is r_i n x F_t, on j r_j n x F_t); stores the new tangential displacement in history[p]
    (zeroed when the spheres do not touch). ``eta_uniform`` > 0 is the normal damping of every
    pair when all masses are equal; otherwise eta_n = alpha_n sqrt(k_n m_i m_j / (m_i + m_j)).
    Shared by the CPU half-list loop and the GPU full-list kernel (the pair seen from j gives
    exactly the opposite force: every input changes sign exactly).
    """
    dx = pos[j, 0] - xi
    dy = pos[j, 1] - yi
    dz = pos[j, 2] - zi
    rj = radius[j]
    rsum = ri + rj
    dist_sq = dx * dx + dy * dy + dz * dz
    if dist_sq >= rsum * rsum:
        if history[p, 0] != 0.0 or history[p, 1] != 0.0 or history[p, 2] != 0.0:
            history[p, 0] = 0.0
            history[p, 1] = 0.0
            history[p, 2] = 0.0
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    dist = math.sqrt(dist_sq)
    inv = 1.0 / dist
    nx = dx * inv
    ny = dy * inv
    nz = dz * inv
    # surface velocity of i relative to j at the contact: v_i - v_j + (r_i w_i + r_j w_j) x n
    wx = oxi + rj * omega[j, 0]
    wy = oyi + rj * omega[j, 1]
    wz = ozi + rj * omega[j, 2]
    vrx = vxi - vel[j, 0] + (wy * nz - wz * ny)
    vry = vyi - vel[j, 1] + (wz * nx - wx * nz)
    vrz = vzi - vel[j, 2] + (wx * ny - wy * nx)
    if eta_uniform > 0.0:
        eta_n = eta_uniform
    else:
        mj = mass[j]
        eta_n = alpha_n * math.sqrt(kn * mi * mj / (mi + mj))
    fx, fy, fz, ftx, fty, ftz, hx, hy, hz = contact_force(
        nx, ny, nz, rsum - dist, vrx, vry, vrz, eta_n, kn, kt, damping_ratio, friction, dt,
        history[p, 0], history[p, 1], history[p, 2],
    )
    history[p, 0] = hx
    history[p, 1] = hy
    history[p, 2] = hz
    return True, fx, fy, fz, ny * ftz - nz * fty, nz * ftx - nx * ftz, nx * fty - ny * ftx


@njit(cache=True)
def _row_forces(i, pos, vel, omega, radius, mass, row_start, neighbor, history,
                kn, kt, alpha_n, eta_uniform, damping_ratio, friction, dt, force, torque):
    """Contacts of particle i with its row of the half list: i's sums are kept in registers and
    written once; each partner j receives the opposite force and its torque r_j n x F_t."""
    xi, yi, zi, vxi, vyi, vzi, oxi, oyi, ozi, ri = sphere_state(i, pos, vel, omega, radius)
    fxi = 0.0
    fyi = 0.0
    fzi = 0.0
    txi = 0.0
    tyi = 0.0
    tzi = 0.0
    for p in range(row_start[i], row_start[i + 1]):
        j = neighbor[p]
        touching, fx, fy, fz, tx, ty, tz = pair_contact(
            xi, yi, zi, vxi, vyi, vzi, oxi, oyi, ozi, ri, mass[i], j, p, pos, vel, omega, radius, mass, history,
            kn, kt, alpha_n, eta_uniform, damping_ratio, friction, dt)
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
        rj = radius[j]
        torque[j, 0] += rj * tx
        torque[j, 1] += rj * ty
        torque[j, 2] += rj * tz
    force[i, 0] += fxi
    force[i, 1] += fyi
    force[i, 2] += fzi
    torque[i, 0] += ri * txi
    torque[i, 1] += ri * tyi
    torque[i, 2] += ri * tzi


@njit(parallel=True, cache=True)
def pair_forces(pos, vel, omega, radius, mass, row_start, neighbor, history, stripes,
                kn, kt, alpha_n, eta_uniform, damping_ratio, friction, dt, force, torque):
    """Add the contact forces and torques of all pairs in the half list to ``force`` and ``torque``.

    Stripes of even index run in parallel first, then the odd ones: a stripe only writes its own
    particles and those of the first column of the next stripe, so threads never collide and the
    summation order is the same for any thread count.
    """
    n_stripes = stripes.shape[0] - 1
    for colour in range(2):
        n_this = (n_stripes - colour + 1) // 2
        for s in prange(n_this):
            stripe = 2 * s + colour
            for i in range(stripes[stripe], stripes[stripe + 1]):
                _row_forces(i, pos, vel, omega, radius, mass, row_start, neighbor, history,
                            kn, kt, alpha_n, eta_uniform, damping_ratio, friction, dt, force, torque)


@njit(cache=True, inline="always")
def wall_contacts(i, pos, vel, omega, radius, mass, box, wall_active, wall_alpha, wall_friction,
                  kn, kt, damping_ratio, dt, wall_history, force, torque):
    """Add the contacts of sphere i with the six planes of the box [0, L] to force[i], torque[i].

    Walls 2a (at 0) and 2a+1 (at L[a]) for axis a. A particle touches at most one wall per axis
    (the box is wider than a particle), so the tangential history is kept per particle and
    axis, ``wall_history[i, a, :]``. The wall is a body of infinite mass: m_eff = m_i.
    Shared by the CPU loop and the GPU kernel.
    """
    r = radius[i]
    for a in range(3):
        x = pos[i, a]
        if x - r < 0.0 and wall_active[2 * a]:
            wall = 2 * a
            delta = r - x
            sign = -1.0
        elif x + r > box[a] and wall_active[2 * a + 1]:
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
        # surface velocity at the contact: v_i + w_i x (r n)
        vrx = vel[i, 0] + r * (omega[i, 1] * nz - omega[i, 2] * ny)
        vry = vel[i, 1] + r * (omega[i, 2] * nx - omega[i, 0] * nz)
        vrz = vel[i, 2] + r * (omega[i, 0] * ny - omega[i, 1] * nx)
        eta_n = wall_alpha[wall] * math.sqrt(kn * mass[i])
        fx, fy, fz, ftx, fty, ftz, hx, hy, hz = contact_force(
            nx, ny, nz, delta, vrx, vry, vrz, eta_n, kn, kt, damping_ratio, wall_friction[wall], dt,
            wall_history[i, a, 0], wall_history[i, a, 1], wall_history[i, a, 2],
        )
        wall_history[i, a, 0] = hx
        wall_history[i, a, 1] = hy
        wall_history[i, a, 2] = hz
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        torque[i, 0] += r * (ny * ftz - nz * fty)
        torque[i, 1] += r * (nz * ftx - nx * ftz)
        torque[i, 2] += r * (nx * fty - ny * ftx)


@njit(parallel=True, cache=True)
def wall_forces(pos, vel, omega, radius, mass, box, wall_active, wall_alpha, wall_friction,
                kn, kt, damping_ratio, dt, wall_history, force, torque):
    """Contacts of every sphere with the box walls (see :func:`wall_contacts`)."""
    for i in prange(pos.shape[0]):
        wall_contacts(i, pos, vel, omega, radius, mass, box, wall_active, wall_alpha, wall_friction,
                      kn, kt, damping_ratio, dt, wall_history, force, torque)
