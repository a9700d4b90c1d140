"""Fluidization correlations and particle-scale estimates, SI units throughout.

Every function is pure and works on floats or numpy arrays (broadcasting).
Symbols: d particle diameter [m], rho_p particle density [kg/m^3], rho_f gas
density [kg/m^3], mu gas dynamic viscosity [Pa s], eps void fraction [-],
g gravitational acceleration [m/s^2].

The drag laws themselves (beta, terminal velocity) live in :mod:`fluidbed.gas.drag`,
the contact law (damping, contact duration) in :mod:`fluidbed.dem.contact`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "G",
    "sphere_volume",
    "sphere_mass",
    "archimedes",
    "particle_reynolds",
    "reynolds_mf_wen_yu",
    "umf_wen_yu",
    "ergun_pressure_gradient",
    "bed_weight_pressure_drop",
    "bed_pressure_drop",
    "bubble_diameter_darton",
    "bubble_rise_velocity_isolated",
    "bubble_rise_velocity",
    "relaxation_time_stokes",
    "relaxation_time_terminal",
]

G = 9.81
"""Standard gravitational acceleration used throughout fluidbed [m/s^2]."""


def sphere_volume(d):
    """Volume of a sphere, V_p = pi d^3 / 6 [m^3]; d in m."""
    return np.pi * np.asarray(d, dtype=float) ** 3 / 6.0


def sphere_mass(d, rho_p):
    """Mass of a sphere, m = rho_p pi d^3 / 6 [kg]; d in m, rho_p in kg/m^3."""
    return rho_p * sphere_volume(d)


def archimedes(d, rho_p, rho_f, mu, g=G):
    """Archimedes number Ar = d^3 rho_f (rho_p - rho_f) g / mu^2 [-].

    Source: the paper's eq. (5) (Liu et al., IHI); e.g. Kunii & Levenspiel,
    *Fluidization Engineering*, 2nd ed. (1991), ch. 3.
    """
    return np.asarray(d, dtype=float) ** 3 * rho_f * (rho_p - rho_f) * g / mu**2


def particle_reynolds(eps, slip, d, rho_f, mu):
    """Particle Reynolds number Re = eps rho_f |u - v| d / mu [-].

    ``slip`` is the interstitial gas-particle slip u - v [m/s] (its magnitude is
    used). For a bed at rest with superficial velocity U, eps |u - v| = U, so
    ``particle_reynolds(1.0, U, ...)`` is the superficial Reynolds number rho_f U d / mu.
    Source: the paper's eq. (4); Gidaspow, *Multiphase Flow and Fluidization* (1994).
    """
    return eps * rho_f * np.abs(slip) * d / mu


def reynolds_mf_wen_yu(ar):
    """Reynolds number at minimum fluidization, Re_mf = sqrt(33.7^2 + 0.0408 Ar) - 33.7 [-].

    Source: Wen & Yu, AIChE J. 12 (1966) 610-612.
    """
    return np.sqrt(33.7**2 + 0.0408 * np.asarray(ar, dtype=float)) - 33.7


def umf_wen_yu(d, rho_p, rho_f, mu, g=G):
    """Minimum fluidization velocity U_mf = Re_mf mu / (rho_f d) [m/s], Re_mf from Wen & Yu (1966).

    Source: Wen & Yu, AIChE J. 12 (1966) 610-612.
    """
    return reynolds_mf_wen_yu(archimedes(d, rho_p, rho_f, mu, g)) * mu / (rho_f * d)


def ergun_pressure_gradient(u, eps, d, rho_f, mu):
    """Ergun's pressure gradient of a packed bed [Pa/m], positive for upward flow:

    -dp/dz = 150 (1-eps)^2 mu U / (eps^3 d^2) + 1.75 (1-eps) rho_f U |U| / (eps^3 d),

    U the superficial gas velocity [m/s]. Source: Ergun, Chem. Eng. Prog. 48 (1952) 89-94.
    """
    u = np.asarray(u, dtype=float)
    viscous = 150.0 * (1.0 - eps) ** 2 * mu * u / (eps**3 * d**2)
    inertial = 1.75 * (1.0 - eps) * rho_f * u * np.abs(u) / (eps**3 * d)
    return viscous + inertial


def bed_weight_pressure_drop(mass, area, g=G):
    """Pressure drop that carries a fluidized bed, dP = M g / A [Pa]; M in kg, A in m^2.

    Buoyancy is neglected (rho_f << rho_p). Source: Kunii & Levenspiel (1991), ch. 3.
    """
    return mass * g / area


def bed_pressure_drop(eps, rho_p, rho_f, height, g=G):
    """Pressure drop over a fluidized bed of height H, dP = (1 - eps)(rho_p - rho_f) g H [Pa].

    Buoyant weight of the solids per unit area. Source: Kunii & Levenspiel (1991), ch. 3.
    """
    return (1.0 - eps) * (rho_p - rho_f) * g * height


def bubble_diameter_darton(u0, umf, h, a0=0.0, g=G):
    """Bubble diameter in a freely bubbling 3-D bed (Darton et al. 1977) [m]:

    D_b = 0.54 (U0 - U_mf)^0.4 (h + 4 sqrt(A0))^0.8 / g^0.2,

    h the height above the distributor [m], A0 the distributor area per orifice
    (catchment area) [m^2]. Default A0 = 0: a porous plate, for which Darton et al.
    state that the distributor length h0 = 4 sqrt(A0) is effectively zero.
    Source: Darton, La Nauze, Davidson & Harrison, Trans. IChemE 55 (1977) 274-280.
    """
    excess = np.maximum(np.asarray(u0, dtype=float) - umf, 0.0)
    return 0.54 * excess**0.4 * (h + 4.0 * np.sqrt(a0)) ** 0.8 / g**0.2


def bubble_rise_velocity_isolated(db, g=G, two_dimensional=False):
    """Rise velocity of an isolated bubble [m/s], D_b its equivalent diameter [m]:

    3-D: u_br = 0.711 sqrt(g D_b)  (Davidson & Harrison, *Fluidised Particles*, 1963);
    2-D (a slab, D_b the equivalent circle diameter): u_br = 0.5 sqrt(g D_b)
    (Pyle & Harrison, Chem. Eng. Sci. 22 (1967) 531-535).
    """
    coefficient = 0.5 if two_dimensional else 0.711
    return coefficient * np.sqrt(g * np.asarray(db, dtype=float))


def bubble_rise_velocity(u0, umf, db, g=G, two_dimensional=False):
    """Rise velocity of a bubble in a freely bubbling bed, u_b = U0 - U_mf + u_br [m/s].

    u_br from :func:`bubble_rise_velocity_isolated` (0.711 in 3-D, 0.5 in 2-D).
    Source: Davidson & Harrison (1963); Kunii & Levenspiel (1991), eq. 6.7.
    """
    return u0 - umf + bubble_rise_velocity_isolated(db, g, two_dimensional)


def relaxation_time_stokes(d, rho_p, mu):
    """Stokes particle relaxation time tau_p = rho_p d^2 / (18 mu) [s].

    Source: e.g. Crowe, Sommerfeld & Tsuji, *Multiphase Flows with Droplets and Particles* (1998).
    """
    return rho_p * np.asarray(d, dtype=float) ** 2 / (18.0 * mu)


def relaxation_time_terminal(u_t, rho_p, rho_f, g=G):
    """Drag-corrected relaxation time of a lone particle, tau = rho_p u_t / ((rho_p - rho_f) g) [s].

    The drag of the actual law at the terminal velocity u_t [m/s] balances the
    buoyant weight, (beta/(1-eps)) u_t V_p = (rho_p - rho_f) V_p g, so the secant
    relaxation time m / (beta V_p / (1-eps)) = rho_p (1-eps)/beta equals this;
    it reduces to :func:`relaxation_time_stokes` in the Stokes regime.
    """
    return rho_p * np.asarray(u_t, dtype=float) / ((rho_p - rho_f) * g)
