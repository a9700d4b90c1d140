"""Contact laws: the normal and tangential force of one contact, and rolling resistance.

Two laws, chosen by ``contact.model`` (:data:`CONTACT_LAWS`):

* ``"linear"``: spring k_n and dashpot, tangential spring k_t with a Coulomb slider (Cundall &
  Strack 1979; Tsuji, Tanaka & Ishida 1992, 1993);
* ``"hertz_mindlin"``: Hertz's normal force F = (4/3) E* sqrt(R*) delta^(3/2) with the damping of
  Tsuji et al. (1992), eta_n = alpha sqrt(m* S_n) (S_n = dF/d delta, so eta_n ~ delta^(1/4); alpha from e
  exactly, Antypov & Elliott 2011), and
  Mindlin's no-slip tangential stiffness k_t = 8 G* sqrt(R* delta) (Mindlin 1949; Di Renzo & Di
  Maio 2004), the same history and Coulomb cap.

Either law may add the constant-torque rolling resistance (Ai, Chen, Rotter & Ooi 2011, their
model A): a torque mu_r R* |F_n| against the relative rolling velocity, limited to what stops the
relative rolling within one step, so that a sphere at rest does not rock (their remedy, here
without a spring).

A law is one small scalar ``@njit`` function of plain numbers (:func:`linear_law`,
:func:`hertz_mindlin_law`) that returns the elastic force and its work, the dashpot and its
integral, and the tangential stiffness at an overlap; :func:`contact_force` does the rest and is the
same for every law. Everything here is a function of numbers (no arrays), so that the parallel CPU
loops and the GPU kernels (:mod:`fluidbed.cuda`) compile the same source. A new law is one such
function, one branch in :func:`contact_law` and one :class:`ContactLaw` entry.

**Time integration of the normal force.** The forces are evaluated once per step of velocity
Verlet (:mod:`fluidbed.dem.integrate`) and act over that step, from half a step before to half a
step after the sample. Two things make the naive evaluation miss the restitution e by up to −16 %
at dt = t_c / 20 for e = 0.2: the dashpot sees the velocity of half a step earlier, and the force
jumps where a contact starts or ends inside a step. Here the normal velocity v_n (of half a step
earlier) is first carried to the middle of the step,

    v* = v_n + [a_n dt/2 (1 − eta_n h) − dF_el h] / (1 + eta_n h),     h = dt / (2 m*),

with a_n the pair's approach acceleration of the last step (from the total forces on both spheres,
which the engine keeps) and dF_el the elastic force's change since then; the dashpot is implicit in
it. At rest a_n = 0 and v* = 0, so static overlaps are exact. The overlap is then taken linear over
the step, delta ± v* dt / 2 at its ends. Where both ends overlap, the force is F_el(delta) + eta_n v*;
where one end does not, it is the exact mean of the force over the part of the step in contact: the
elastic work and the dashpot integral between the two ends, over their distance and over dt. A
contact is therefore counted from the step whose end overlaps (delta + |v_n| dt / 2 > 0), which may
be just before the spheres touch. The rebound keeps e within 1 % for e = 0.1-0.99 at the default step
for every phase of the first touch, for either law (tests/test_contact_laws.py); the error is second
order in dt, and the default step is t_c / 20, or shorter where e < 0.3 (:func:`steps_per_contact`).
The normal force is not clamped at zero (as LAMMPS ``gran/hooke``): it may turn slightly attractive
just before separation, as the continuous equations that give the rebound e do.

Conventions for one contact between sphere i and a partner j (a sphere or a wall): ``n`` is the
unit vector from the centre of i towards the contact, ``delta`` the overlap, ``v_rel`` the velocity
of i's surface relative to j's at the contact point, ``w_rel`` the angular velocity of i relative to
j. SI units: lengths [m], velocities [m/s], masses [kg], moments of inertia [kg m^2], forces [N].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from collections.abc import Callable

from numba import njit

__all__ = [
    "CONTACT_LAWS",
    "ContactLaw",
    "contact_law_code",
    "damping_factor",
    "hertz_damping_factor",
    "contact_duration",
    "hertz_contact_duration",
    "steps_per_contact",
    "linear_law",
    "hertz_mindlin_law",
    "contact_law",
    "contact_force",
    "effective_modulus",
    "effective_shear_modulus",
]


# ---------------------------------------------------------------------------------------- the laws
@njit(cache=True)
def linear_law(delta, r_eff, m_eff, kn, kt, alpha):
    """Linear spring-dashpot at overlap ``delta`` (taken as 0 where negative).

    F_el = k_n delta, its work W = k_n delta^2 / 2, eta_n = alpha sqrt(k_n m*) (:func:`damping_factor`),
    its integral over the overlap H = eta_n delta, k_t constant, the stiffness S_n = dF_el/d delta = k_n.
    Returns (F_el [N], W [J], eta_n [kg/s], H [kg m/s], k_t [N/m], S_n [N/m]). ``r_eff`` is not used.
    """
    d = max(delta, 0.0)
    eta = alpha * math.sqrt(kn * m_eff)
    f = kn * d
    return f, 0.5 * f * d, eta, eta * d, kt, kn


@njit(cache=True)
def hertz_mindlin_law(delta, r_eff, m_eff, e_star, g_star, alpha):
    """Hertz-Mindlin at overlap ``delta`` (taken as 0 where negative), R* = ``r_eff``, m* = ``m_eff``.

    a = sqrt(R* delta) (the contact radius); F_el = (4/3) E* a delta, W = (2/5) F_el delta;
    S_n = dF_el/d delta = 2 E* a; eta_n = alpha sqrt(m* S_n) ~ delta^(1/4) (Tsuji et al. 1992; alpha from
    :func:`hertz_damping_factor`), H = (4/5) eta_n delta; k_t = 8 G* a (Mindlin). E* [Pa] and G* [Pa]
    from :func:`effective_modulus` and :func:`effective_shear_modulus`. Returns (F_el, W, eta_n, H, k_t, S_n).
    """
    d = max(delta, 0.0)
    a = math.sqrt(r_eff * d)
    f = (4.0 / 3.0) * e_star * a * d
    s_n = 2.0 * e_star * a
    eta = alpha * math.sqrt(s_n * m_eff)
    return f, 0.4 * f * d, eta, 0.8 * eta * d, 8.0 * g_star * a, s_n


@njit(cache=True)
def contact_law(law, delta, r_eff, m_eff, p0, p1, p2):
    """The law with code ``law`` (:data:`CONTACT_LAWS`) and parameters (p0, p1, p2) at overlap ``delta``."""
    if law == 1:
        return hertz_mindlin_law(delta, r_eff, m_eff, p0, p1, p2)
    return linear_law(delta, r_eff, m_eff, p0, p1, p2)


@njit(cache=True, inline="always")
def contact_force(
    law, p0, p1, p2, tangential_damping_ratio, friction, rolling_friction,
    nx, ny, nz, delta, vrx, vry, vrz, an, wrx, wry, wrz, m_eff, r_eff, i_eff, dt, hx, hy, hz,
):
    """Force and rolling torque on sphere i from one contact, and the contact's new tangential displacement.

    Normal: the law's F_el + eta_n v_n integrated over the step as the module docstring says, along -n
    (v_n = v_rel . n > 0 approaching). Tangential (Cundall-Strack spring with history): the stored
    displacement xi = (hx, hy, hz) is first turned into the current tangent plane (length kept), then
    xi += v_t dt, F_t = -k_t xi - eta_t v_t with eta_t = ratio * eta_n, capped by Coulomb's
    |F_t| <= mu_f |F_n|; on slip xi is reset to the cap, xi = -(F_t + eta_t v_t) / k_t. Rolling: with
    w_r the part of w_rel normal to n, M = -min(mu_r R* |F_n|, I* |w_r| / dt) w_r / |w_r| (I* the
    effective moment of inertia of the relative rotation, ``i_eff``).

    Returns (fx, fy, fz, ftx, fty, ftz, mx, my, mz, hx, hy, hz): the total force on i [N], its tangential
    part [N] (the caller turns it into torques with the lever arms), the rolling torque on i [N m] (the
    partner gets -M) and the displacement [m] to store.
    """
    vn = vrx * nx + vry * ny + vrz * nz
    f_el, _, eta_n, _, kt, s_n = contact_law(law, delta, r_eff, m_eff, p0, p1, p2)
    # the elastic force's change over the last step (the overlap was delta - v_n dt): all of it at the first
    # touch, else S_n times the overlap's change (exact for the linear law)
    before = delta - vn * dt
    change = f_el if before <= 0.0 else (s_n * (delta - before) if delta > 0.0 else -s_n * before)
    half = 0.5 * dt / m_eff
    damp = eta_n * half
    v_mid = vn + (0.5 * dt * an * (1.0 - damp) - change * half) / (1.0 + damp)
    start = delta - 0.5 * v_mid * dt
    end = delta + 0.5 * v_mid * dt
    if start >= 0.0 and end >= 0.0:
        fn_mag = f_el + eta_n * v_mid
    elif end != start:  # in contact over part of the step only: the mean of the force over the step
        _, w_end, _, h_end, _, _ = contact_law(law, end, r_eff, m_eff, p0, p1, p2)
        _, w_start, _, h_start, _, _ = contact_law(law, start, r_eff, m_eff, p0, p1, p2)
        fn_mag = (w_end - w_start) / (end - start) + (h_end - h_start) / dt
    else:  # apart and at rest
        fn_mag = 0.0
    fn = -fn_mag
    # tangential relative velocity
    vtx = vrx - vn * nx
    vty = vry - vn * ny
    vtz = vrz - vn * nz
    # rotate the stored displacement into the current tangent plane, keeping its length
    # (written without branches: a contact's first step, with no history, gives hn = 0 and s = 1, the same bits)
    h_sq = hx * hx + hy * hy + hz * hz
    hn = hx * nx + hy * ny + hz * nz
    hx -= hn * nx
    hy -= hn * ny
    hz -= hn * nz
    p_sq = hx * hx + hy * hy + hz * hz
    s = math.sqrt(h_sq / p_sq) if p_sq > 0.0 else 1.0
    hx = hx * s + vtx * dt
    hy = hy * s + vty * dt
    hz = hz * s + vtz * dt
    eta_t = tangential_damping_ratio * eta_n
    ftx = -kt * hx - eta_t * vtx
    fty = -kt * hy - eta_t * vty
    ftz = -kt * hz - eta_t * vtz
    ft_sq = ftx * ftx + fty * fty + ftz * ftz
    cap = friction * abs(fn)
    slip = ft_sq > cap * cap
    s = cap / math.sqrt(ft_sq) if slip else 1.0
    ftx *= s
    fty *= s
    ftz *= s
    if slip and kt > 0.0:
        hx = -(ftx + eta_t * vtx) / kt
        hy = -(fty + eta_t * vty) / kt
        hz = -(ftz + eta_t * vtz) / kt
    elif slip:
        hx = 0.0
        hy = 0.0
        hz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    if rolling_friction > 0.0:
        wn = wrx * nx + wry * ny + wrz * nz
        rx = wrx - wn * nx
        ry = wry - wn * ny
        rz = wrz - wn * nz
        w_r = math.sqrt(rx * rx + ry * ry + rz * rz)
        if w_r > 0.0:
            s = -min(rolling_friction * r_eff * abs(fn), i_eff * w_r / dt) / w_r
            mx = s * rx
            my = s * ry
            mz = s * rz
    return fn * nx + ftx, fn * ny + fty, fn * nz + ftz, ftx, fty, ftz, mx, my, mz, hx, hy, hz


# ---------------------------------------------------------------------------------------- damping, t_c
def damping_factor(restitution: float) -> float:
    """alpha(e) = 2 |ln e| / sqrt(pi^2 + ln^2 e) of the linear law: eta_n = alpha sqrt(k_n m*) gives a free
    rebound ratio e (the damped linear oscillator's half period; Tsuji et al. 1993) [-]."""
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return 2.0 * abs(ln_e) / math.sqrt(math.pi * math.pi + ln_e * ln_e)


def hertz_damping_factor(restitution: float) -> float:
    """alpha of the Hertz law's damping eta_n = alpha sqrt(m* S_n) that gives the rebound ratio e [-]:
    alpha = sqrt(5/6) 2 |ln e| / sqrt(pi^2 + ln^2 e), exact for this damping (Antypov & Elliott 2011; the
    form LIGGGHTS uses), and independent of the impact speed (Tsuji et al. 1992). Checked against a numerical
    solution of the impact in tests/test_contact_laws.py."""
    return math.sqrt(5.0 / 6.0) * damping_factor(restitution)


def contact_duration(stiffness: float, effective_mass: float, restitution: float) -> float:
    """t_c = pi / sqrt(k/m* - eta_n^2 / (4 m*^2)) of the linear law [s] (damped linear oscillator, half period)."""
    eta = damping_factor(restitution) * math.sqrt(stiffness * effective_mass)
    omega_sq = stiffness / effective_mass - eta * eta / (4.0 * effective_mass * effective_mass)
    return math.pi / math.sqrt(omega_sq)


def hertz_contact_duration(effective_mass: float, effective_radius: float, e_star: float, velocity: float) -> float:
    """t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) of an elastic head-on Hertz contact at impact speed ``velocity``
    [s] (Johnson 1985, section 11.4); the damping of e < 1 lengthens it a little."""
    return 2.87 * (effective_mass**2 / (effective_radius * e_star**2 * velocity)) ** 0.2


def steps_per_contact(restitution: float, requested: float) -> float:
    """DEM steps per contact duration: ``requested`` (time.steps_per_contact), or 30 alpha(e) where that
    is more (e below about 0.3), so that the rebound keeps e within 1 % (the step's error in e grows as
    (alpha dt / t_c)^2; measured in tests/test_contact_laws.py) [-]."""
    return max(requested, 30.0 * damping_factor(restitution))


def effective_modulus(young_modulus: float, poisson_ratio: float, partner_modulus: float | None = None,
                      partner_poisson: float | None = None) -> float:
    """E* = 1 / ((1 - nu_i^2) / E_i + (1 - nu_j^2) / E_j) [Pa]; the partner is the same material when not
    given (a wall of the particles' material: E* = E / (2 (1 - nu^2)))."""
    e_j = young_modulus if partner_modulus is None else partner_modulus
    nu_j = poisson_ratio if partner_poisson is None else partner_poisson
    return 1.0 / ((1.0 - poisson_ratio**2) / young_modulus + (1.0 - nu_j**2) / e_j)


def effective_shear_modulus(young_modulus: float, poisson_ratio: float) -> float:
    """G* = 1 / (2 (2 - nu_i)(1 + nu_i) / E_i + the same for j) for two bodies of one material [Pa]."""
    return 1.0 / (4.0 * (2.0 - poisson_ratio) * (1.0 + poisson_ratio) / young_modulus)


# ---------------------------------------------------------------------------------------- registry
def _linear_parameters(contact, restitution: float) -> tuple[float, float, float]:
    """(k_n [N/m], k_t [N/m], alpha [-]) of :func:`linear_law`."""
    return contact.stiffness, contact.tangential_stiffness, damping_factor(restitution)


def _hertz_mindlin_parameters(contact, restitution: float) -> tuple[float, float, float]:
    """(E* [Pa], G* [Pa], alpha [-]) of :func:`hertz_mindlin_law` (walls of the particles' material)."""
    e, nu = contact.young_modulus, contact.poisson_ratio
    return effective_modulus(e, nu), effective_shear_modulus(e, nu), hertz_damping_factor(restitution)


@dataclass(frozen=True)
class ContactLaw:
    """One contact law: its case name, the integer code the kernels take, what it is, and its parameters
    (p0, p1, p2) of :func:`contact_law` from a :class:`fluidbed.dem.system.ContactParameters` and the
    restitution of the contact."""

    name: str
    code: int
    description: str
    reference: str
    parameters: Callable[[object, float], tuple[float, float, float]]


CONTACT_LAWS = {
    law.name: law
    for law in (
        ContactLaw("linear", 0, "linear spring k_n and dashpot, tangential spring k_t = ratio k_n, Coulomb slider",
                   "Cundall & Strack 1979; Tsuji, Tanaka & Ishida 1993", _linear_parameters),
        ContactLaw("hertz_mindlin", 1, "Hertz normal force from E and nu with Tsuji's damping, Mindlin no-slip "
                   "tangential stiffness, Coulomb slider", "Hertz 1882; Mindlin 1949; Tsuji, Tanaka & Ishida 1992", _hertz_mindlin_parameters),
    )
}
"""The contact laws by case name (``contact.model``)."""


def contact_law_code(name: str) -> int:
    """Integer code of the contact law ``name`` (a :data:`CONTACT_LAWS` key)."""
    try:
        return CONTACT_LAWS[name].code
    except KeyError:
        raise ValueError(f"unknown contact law {name!r}; known: {', '.join(CONTACT_LAWS)}") from None

