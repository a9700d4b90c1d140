"""Contact laws: the linear spring-dashpot with a Coulomb friction slider (Tsuji et al. 1993).

Every function here is a small scalar ``@njit`` function of plain numbers, so that the
parallel CPU loops and the GPU kernels (:mod:`fluidbed.cuda`) call the same physics.

Conventions for one contact between sphere i and a partner j (a sphere or a wall):
``n`` is the unit vector from the centre of i towards the contact, ``delta`` the overlap,
``v_rel`` the velocity of i's surface relative to j's surface at the contact point.
The normal force is **not clamped** (as LAMMPS ``gran/hooke``): it may turn slightly
attractive just before separation, and the restitution coefficient is then exactly ``e``.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = [
    "normal_damping_coefficient",
    "damping_factor",
    "contact_duration",
    "contact_force",
]


@njit(cache=True)
def damping_factor(restitution: float) -> float:
    """alpha(e) = 2 |ln e| / sqrt(pi^2 + ln^2 e), so that eta_n = alpha sqrt(k_n m_eff) [-].

    Linear spring-dashpot whose free rebound ratio is e (physics.md section 1; Tsuji et al. 1993).
    """
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return 2.0 * abs(ln_e) / math.sqrt(math.pi * math.pi + ln_e * ln_e)


@njit(cache=True)
def normal_damping_coefficient(stiffness: float, effective_mass: float, restitution: float) -> float:
    """eta_n = 2 sqrt(k_n m_eff) |ln e| / sqrt(pi^2 + ln^2 e) [kg/s]."""
    return damping_factor(restitution) * math.sqrt(stiffness * effective_mass)


@njit(cache=True)
def contact_duration(stiffness: float, effective_mass: float, restitution: float) -> float:
    """t_c = pi / sqrt(k/m_eff - eta_n^2 / (4 m_eff^2)) [s] (damped linear oscillator, half period)."""
    eta = normal_damping_coefficient(stiffness, effective_mass, restitution)
    omega_sq = stiffness / effective_mass - eta * eta / (4.0 * effective_mass * effective_mass)
    return math.pi / math.sqrt(omega_sq)


@njit(cache=True, inline="always")
def contact_force(
    nx, ny, nz, delta, vrx, vry, vrz, eta_n,
    kn, kt, tangential_damping_ratio, friction, dt, hx, hy, hz,
):
    """Force on sphere i from one contact, and the contact's new tangential spring displacement.

    Normal: F_n = -(k_n delta + eta_n v_n) n with the damping eta_n = alpha(e) sqrt(k_n m_eff)
    (:func:`normal_damping_coefficient`, computed by the caller) and v_n = v_rel . n (> 0 approaching).
    Tangential (Cundall-Strack spring with history, Tsuji et al. 1993): the stored displacement
    xi = (hx, hy, hz) is first projected onto the current tangent plane (magnitude kept), then
    xi += v_t dt, F_t = -k_t xi - eta_t v_t with eta_t = ratio * eta_n, and capped by Coulomb:
    |F_t| <= mu_f |F_n|; on slip the spring is reset to the cap, xi = -(F_t + eta_t v_t) / k_t.

    Parameters are SI: delta [m], velocities [m/s], eta_n [kg/s], kn/kt [N/m], dt [s], xi [m].
    Pure function of numbers (no arrays), so that the CPU loops and the GPU kernels
    (:mod:`fluidbed.cuda`) call the same code. Returns (fx, fy, fz, ftx, fty, ftz, hx, hy, hz):
    total force on i [N], its tangential part [N] (the torque on i is (r_i n) x F_t) and the
    updated displacement [m], which the caller stores.
    """
    eta_t = tangential_damping_ratio * eta_n
    vn = vrx * nx + vry * ny + vrz * nz
    fn = -(kn * delta + eta_n * vn)
    # tangential relative velocity
    vtx = vrx - vn * nx
    vty = vry - vn * ny
    vtz = vrz - vn * nz
    # rotate the stored displacement into the current tangent plane, keeping its length
    h_sq = hx * hx + hy * hy + hz * hz
    if h_sq > 0.0:
        hn = hx * nx + hy * ny + hz * nz
        hx -= hn * nx
        hy -= hn * ny
        hz -= hn * nz
        p_sq = hx * hx + hy * hy + hz * hz
        if p_sq > 0.0:
            s = math.sqrt(h_sq / p_sq)
            hx *= s
            hy *= s
            hz *= s
    hx += vtx * dt
    hy += vty * dt
    hz += vtz * dt
    ftx = -kt * hx - eta_t * vtx
    fty = -kt * hy - eta_t * vty
    ftz = -kt * hz - eta_t * vtz
    ft_sq = ftx * ftx + fty * fty + ftz * ftz
    cap = friction * abs(fn)
    if ft_sq > cap * cap:
        s = cap / math.sqrt(ft_sq)
        ftx *= s
        fty *= s
        ftz *= s
        if kt > 0.0:
            hx = -(ftx + eta_t * vtx) / kt
            hy = -(fty + eta_t * vty) / kt
            hz = -(ftz + eta_t * vtz) / kt
    return fn * nx + ftx, fn * ny + fty, fn * nz + ftz, ftx, fty, ftz, hx, hy, hz
