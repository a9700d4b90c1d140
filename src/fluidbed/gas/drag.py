"""Gas-particle drag laws (SI units) and their registry.

Every law gives the momentum-exchange coefficient beta [kg/(m^3 s)]: the drag
per unit volume of mixture is beta (u - v), and the drag on one particle is
(docs/physics.md §2, the paper's eq. 10)

    F_D = beta / (1 - eps) * (u - v) * V_p,      V_p = pi d^3 / 6,

with the pressure-gradient force -V_p grad p added separately. Arguments are
plain floats: eps void fraction [-], slip = |u - v| [m/s], d particle diameter
[m], rho_f gas density [kg/m^3], mu gas viscosity [Pa s]. Re = eps rho_f |u - v| d / mu
unless a law says otherwise.

A law is one scalar ``@njit(cache=True)`` function of (eps, slip, d, rho_f, mu) that
returns beta / (1 - eps) [kg/(m^3 s)] without dividing by (1 - eps) or by the slip, so
that it is finite at eps = 1 (an isolated particle) and at zero slip, plus one
:class:`DragLaw` entry in DRAG_LAW_REGISTRY. Everything else comes from the registry: the
integer codes the kernels take (a law's position), DRAG_LAWS, :func:`drag_law_code`, the
dispatcher below, the names the case schema accepts for ``gas.drag`` and the list
``fluidbed cases`` prints.

The kernels call :func:`drag_coefficient_per_volume` (law code, eps, slip, d, rho_f, mu)
inside the numba CPU loops and, compiled from the same source, on the GPU; it must inline
there, so it is an if-chain on the code with one branch per law. The chain is generated
from the registry when this module is imported (:func:`_generated_dispatcher`), not written
out, and costs what a written one costs. numba caches a function by its own source file
only: after this file changes, the cached kernels that inline the dispatcher
(fluidbed/coupling.py) keep the old chain until their own file changes or numba's cache
files (__pycache__/*.nbi, *.nbc) are removed.
"""

import math
from dataclasses import dataclass
from typing import Any

from numba import njit
from scipy.optimize import brentq


@njit(cache=True)
def _coef_gidaspow(eps, slip, d, rho_f, mu):
    """beta/(1-eps) of Gidaspow (1994), as in Tsuji et al. (1993) and the paper's eq. 11.

    eps <= 0.8 (Ergun 1952):  beta/(1-eps) = 150 (1-eps) mu/(eps d^2) + 1.75 rho_f |u-v|/d
    eps >  0.8 (Wen & Yu 1966): beta/(1-eps) = 0.75 C_D rho_f |u-v|/d eps^-1.65
        = 0.75 (C_D Re) mu eps^-2.65 / d^2,  Re = eps rho_f |u-v| d / mu,
        C_D Re = 24 (1 + 0.15 Re^0.687) for Re < 1000, else 0.44 Re (Schiller & Naumann 1933).
    """
    if eps <= 0.8:
        return 150.0 * (1.0 - eps) * mu / (eps * d * d) + 1.75 * rho_f * slip / d
    re = eps * rho_f * slip * d / mu
    if re < 1000.0:
        cd_re = 24.0 * (1.0 + 0.15 * re**0.687)
    else:
        cd_re = 0.44 * re
    return 0.75 * cd_re * mu * eps**-2.65 / (d * d)


@njit(cache=True)
def _coef_di_felice(eps, slip, d, rho_f, mu):
    """beta/(1-eps) of Di Felice (1994), Int. J. Multiphase Flow 20, 153-159.

    F_D = 0.5 C_D rho_f (pi d^2/4) eps^2 |u-v| (u-v) eps^-chi, so
    beta/(1-eps) = 0.75 C_D rho_f |u-v| eps^(2-chi) / d = 0.75 (C_D Re) mu eps^(1-chi) / d^2,
    C_D = (0.63 + 4.8/sqrt(Re))^2 (Dallavalle), chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)^2 / 2),
    Re = eps rho_f |u-v| d / mu. At Re -> 0, chi -> 3.7 (used exactly for Re = 0).
    """
    re = eps * rho_f * slip * d / mu
    if re > 0.0:
        chi = 3.7 - 0.65 * math.exp(-0.5 * (1.5 - math.log10(re)) ** 2)
    else:
        chi = 3.7
    cd_re = (0.63 * math.sqrt(re) + 4.8) ** 2
    return 0.75 * cd_re * mu * eps ** (1.0 - chi) / (d * d)


@njit(cache=True)
def _coef_beetstra(eps, slip, d, rho_f, mu):
    """beta/(1-eps) of Beetstra, van der Hoef & Kuipers (2007), AIChE J. 53, 489-501 (monodisperse).

    beta = 18 mu eps phi F / d^2 with phi = 1 - eps, Re = eps rho_f |u-v| d / mu and
    F = 10 phi/eps^2 + eps^2 (1 + 1.5 sqrt(phi))
        + 0.413 Re/(24 eps^2) (1/eps + 3 phi eps + 8.4 Re^-0.343) / (1 + 10^(3 phi) Re^-(1 + 4 phi)/2),
    F being the drag (without the mean-pressure-gradient part) normalised by 3 pi mu d eps |u-v|.
    Limits: F -> 1 (Stokes) for phi, Re -> 0; F -> 10 phi/eps^3 (Carman-Kozeny, 180) at low Re.
    The Re term is evaluated multiplied through by Re^((1+4 phi)/2), finite at Re = 0.
    """
    phi = 1.0 - eps
    re = eps * rho_f * slip * d / mu
    b = 0.5 * (1.0 + 4.0 * phi)
    f_low = 10.0 * phi / (eps * eps) + eps * eps * (1.0 + 1.5 * math.sqrt(phi))
    f_re = (
        0.413
        / (24.0 * eps * eps)
        * (re ** (1.0 + b) * (1.0 / eps + 3.0 * phi * eps) + 8.4 * re ** (1.0 + b - 0.343))
        / (re**b + 10.0 ** (3.0 * phi))
    )
    return 18.0 * mu * eps * (f_low + f_re) / (d * d)


@njit(cache=True)
def _coef_koch_hill(eps, slip, d, rho_f, mu):
    """beta/(1-eps) of Hill, Koch & Ladd (2001), in the form of Benyahia, Syamlal & O'Brien (2006).

    Hill, Koch & Ladd, J. Fluid Mech. 448, 213-241 and 243-278 (lattice-Boltzmann drag of random
    arrays); Benyahia, Syamlal & O'Brien, Powder Technol. 162, 166-174 (the fits over all Re and
    phi, MFiX's KOCH_HILL). With phi = 1 - eps and HKL's Reynolds number Re = eps rho_f |u-v| d / (2 mu)
    (particle radius and superficial slip: half fluidbed's Re),

        beta = 18 mu eps^2 phi F / d^2,   so   beta/(1-eps) = 18 mu eps^2 F / d^2,
        F = F_0 + F_1 Re^2  for Re <= Re_T2,   F = F_2 + F_3 Re  above,
        Re_T2 = (F_3 + sqrt(F_3^2 - 4 F_1 (F_0 - F_2))) / (2 F_1)   (where the two pieces meet),
        w = exp(-10 (0.4 - phi) / phi),
        F_0 = (1-w) (1 + 3 sqrt(phi/2) + 135/64 phi ln phi + 17.14 phi)
                    / (1 + 0.681 phi - 8.48 phi^2 + 8.16 phi^3) + w 10 phi / eps^3   (phi < 0.4),
        F_2 = (1-w) (1 + 3 sqrt(phi/2) + 135/64 phi ln phi + 17.89 phi)
                    / (1 + 0.681 phi - 11.03 phi^2 + 15.41 phi^3) + w 10 phi / eps^3  (phi < 0.4),
        F_0 = F_2 = 10 phi / eps^3 (Carman-Kozeny)  for phi >= 0.4,
        F_1 = sqrt(2/phi) / 40  (phi <= 0.1),   0.11 + 5.1e-4 exp(11.6 phi)  (phi > 0.1),
        F_3 = 0.9351 phi + 0.03667  (phi < 0.0953),   0.0673 + 0.212 phi + 0.0232 / eps^5  above.

    Continuous in Re (Re_T2 is where the pieces meet) and at phi = 0.4 (w = 1 there); the published
    fits jump at phi = 0.1 (F_1: sqrt(20)/40 = 0.111803 against 0.111627) and at phi = 0.0953 (F_3,
    by 2e-5 of itself). Dilute limit: the fits are for phi > 0.01; Benyahia et al. and MFiX switch below it
    to F = 1 + 3/8 Re up to Re_T1 = (F_2 - 1)/(3/8 - F_3), which jumps at Re -> 0 from F_0(0.01) = 1.279
    to 1. fluidbed keeps the phi > 0.01 pieces down to phi -> 0 instead: F_0, F_2 -> 1 and Re_T2 -> 0
    (F_1 grows as phi^-1/2), so F -> 1 + 0.03667 Re continuously, which is also where that dilute branch
    ends at phi = 0 (Re_T1 -> 0); eps = 1 takes this limit. An isolated sphere then feels
    3 pi mu d |u-v| (1 + 0.0183 Re_p), Re_p = rho_f |u-v| d / mu: Stokes at Re_p -> 0, but 38 % below
    Schiller-Naumann at Re_p = 100.
    """
    phi = 1.0 - eps
    re = 0.5 * eps * rho_f * slip * d / mu
    if phi < 0.0953:
        f3 = 0.9351 * phi + 0.03667
    else:
        f3 = 0.0673 + 0.212 * phi + 0.0232 / eps**5
    if phi <= 0.0:
        return 18.0 * mu * (1.0 + f3 * re) / (d * d)
    if phi < 0.4:
        w = math.exp(-10.0 * (0.4 - phi) / phi)
        dilute = 1.0 + 3.0 * math.sqrt(0.5 * phi) + 135.0 / 64.0 * phi * math.log(phi)
        dense = w * 10.0 * phi / eps**3
        f0 = (1.0 - w) * (dilute + 17.14 * phi) / (1.0 + 0.681 * phi - 8.48 * phi**2 + 8.16 * phi**3) + dense
        f2 = (1.0 - w) * (dilute + 17.89 * phi) / (1.0 + 0.681 * phi - 11.03 * phi**2 + 15.41 * phi**3) + dense
    else:
        f0 = f2 = 10.0 * phi / eps**3
    if phi <= 0.1:
        f1 = math.sqrt(2.0 / phi) / 40.0
    else:
        f1 = 0.11 + 5.1e-4 * math.exp(11.6 * phi)
    re_t2 = (f3 + math.sqrt(f3 * f3 - 4.0 * f1 * (f0 - f2))) / (2.0 * f1)
    if re <= re_t2:
        f = f0 + f1 * re * re
    else:
        f = f2 + f3 * re
    return 18.0 * mu * eps * eps * f / (d * d)


@njit(cache=True)
def _coef_syamlal_obrien(eps, slip, d, rho_f, mu):
    """beta/(1-eps) of Syamlal & O'Brien (1987, 1989), as in the MFiX theory guide (Syamlal et al. 1993).

    The single-sphere drag of Dallavalle (1948), C_D(x) = (0.63 + 4.8/sqrt(x))^2, evaluated at
    Re_s / V_r and corrected by the ratio V_r of a suspension's terminal velocity to a single
    particle's, from the Richardson-Zaki fit of Garside & Al-Dibouni (1977):

        beta = 3/4 eps (1 - eps) rho_f |u-v| C_D(Re_s / V_r) / (V_r^2 d),
        Re_s = rho_f |u-v| d / mu   (the law's own: without eps, fluidbed's Re over eps),
        V_r = (A - 0.06 Re_s + sqrt((0.06 Re_s)^2 + 0.12 Re_s (2 B - A) + A^2)) / 2,
        A = eps^4.14,   B = 0.8 eps^1.28 (eps <= 0.85),   B = eps^2.65 (eps > 0.85),

    so beta/(1-eps) = 0.75 mu eps (0.63 sqrt(Re_s/V_r) + 4.8)^2 / (V_r d^2). V_r goes from A at
    Re_s -> 0 (beta/(1-eps) -> 17.28 mu eps^-3.14 / d^2) to B at high Re_s; at eps = 1, A = B = V_r = 1:
    Dallavalle's single sphere, 0.96 of Stokes at Re_s -> 0 (4.8^2 = 23.04 against 24). The switch of B at
    eps = 0.85 is discontinuous by construction (0.8 * 0.85^1.28 = 0.649750 against 0.85^2.65 = 0.650070;
    continuity would need the exponent 1.28 + ln 0.8 / ln 0.85 = 2.653): beta is continuous there at
    Re_s -> 0 and drops by up to 0.1 % at high Re_s (beta ~ 1/V_r^2 there).
    """
    re = rho_f * slip * d / mu
    a = eps**4.14
    if eps <= 0.85:
        b = 0.8 * eps**1.28
    else:
        b = eps**2.65
    x = 0.06 * re
    v_r = 0.5 * (a - x + math.sqrt(x * x + 2.0 * x * (2.0 * b - a) + a * a))
    return 0.75 * mu * eps * (0.63 * math.sqrt(re / v_r) + 4.8) ** 2 / (v_r * d * d)


@dataclass(frozen=True)
class DragLaw:
    """One entry of DRAG_LAW_REGISTRY.

    name: the value of ``gas.drag`` in a case file; coefficient: the law's scalar ``@njit``
    function beta/(1-eps)(eps, slip, d, rho_f, mu) [kg/(m^3 s)], defined in this module;
    reference: where the law is published; description: one line on what it is.
    """

    name: str
    coefficient: Any
    reference: str
    description: str


DRAG_LAW_REGISTRY: tuple[DragLaw, ...] = (
    DragLaw("gidaspow", _coef_gidaspow, "Gidaspow (1994); Ergun (1952); Wen & Yu (1966)",
            "Ergun for eps <= 0.8, Wen-Yu above (the paper's law; discontinuous at eps = 0.8)"),
    DragLaw("di_felice", _coef_di_felice, "Di Felice (1994), Int. J. Multiphase Flow 20, 153-159",
            "Dallavalle's single sphere times the voidage function eps^-chi(Re)"),
    DragLaw("beetstra", _coef_beetstra, "Beetstra, van der Hoef & Kuipers (2007), AIChE J. 53, 489-501",
            "lattice-Boltzmann fit for monodisperse arrays, 0 < Re < 1000"),
    DragLaw("koch_hill", _coef_koch_hill,
            "Hill, Koch & Ladd (2001), J. Fluid Mech. 448; Benyahia, Syamlal & O'Brien (2006), Powder Technol. 162",
            "lattice-Boltzmann fits of random arrays, low- and moderate-Re pieces joined where they meet"),
    DragLaw("syamlal_obrien", _coef_syamlal_obrien,
            "Syamlal & O'Brien (1987, 1989); Garside & Al-Dibouni (1977)",
            "Dallavalle's single sphere at the suspension's terminal-velocity ratio V_r(eps, Re)"),
)
"""The drag laws; a law's integer code (what the kernels take) is its position."""

DRAG_LAWS: dict[str, int] = {law.name: code for code, law in enumerate(DRAG_LAW_REGISTRY)}
"""Drag law name -> integer code."""


def _generated_dispatcher(laws):
    """The Python function drag_coefficient_per_volume: ``if law_code == i: return <law i>(...)``
    for every law of ``laws``, then an error. Compiled under this file's name so that numba can
    cache it (numba caches a function under its source file); each law's function must be a
    global of this module."""
    lines = ["def drag_coefficient_per_volume(law_code, eps, slip, d, rho_f, mu):",
             '    """beta/(1-eps) [kg/(m^3 s)] for the law with integer code `law_code` (see DRAG_LAWS).',
             "",
             "    The drag on one particle is this times (u - v) V_p; finite at eps = 1 and slip = 0.",
             "    Generated from DRAG_LAW_REGISTRY (_generated_dispatcher).",
             '    """']
    for code, law in enumerate(laws):
        name = law.coefficient.__name__
        if globals().get(name) is not law.coefficient:
            raise ValueError(f"drag law {law.name!r}: its function {name} is not a global of {__name__}")
        lines += [f"    if law_code == {code}:", f"        return {name}(eps, slip, d, rho_f, mu)"]
    lines.append('    raise ValueError("unknown drag law code")')
    namespace = {}
    exec(compile("\n".join(lines) + "\n", __file__, "exec"), globals(), namespace)
    return namespace["drag_coefficient_per_volume"]


drag_coefficient_per_volume = njit(cache=True)(_generated_dispatcher(DRAG_LAW_REGISTRY))


@njit(cache=True)
def beta(law_code, eps, slip, d, rho_f, mu):
    """Momentum-exchange coefficient beta [kg/(m^3 s)] for the law `law_code` (see DRAG_LAWS)."""
    return (1.0 - eps) * drag_coefficient_per_volume(law_code, eps, slip, d, rho_f, mu)


@njit(cache=True)
def beta_gidaspow(eps, slip, d, rho_f, mu):
    """Gidaspow beta [kg/(m^3 s)] (docs/physics.md §2): Ergun for eps <= 0.8, Wen-Yu above.

    Ergun: beta = 150 (1-eps)^2 mu/(eps d^2) + 1.75 (1-eps) rho_f |u-v|/d;
    Wen-Yu: beta = 0.75 C_D eps (1-eps) rho_f |u-v|/d eps^-2.65. The combination is
    discontinuous at eps = 0.8 by construction: crossing to Wen-Yu, beta drops by 13 % at
    Re -> 0 and by up to a factor 3.7 at high Re (Ergun's 1.75 against Wen-Yu's 0.44 C_D).
    """
    return (1.0 - eps) * _coef_gidaspow(eps, slip, d, rho_f, mu)


@njit(cache=True)
def beta_di_felice(eps, slip, d, rho_f, mu):
    """Di Felice (1994) beta [kg/(m^3 s)] = 0.75 C_D (1-eps) rho_f |u-v| eps^(2-chi)/d."""
    return (1.0 - eps) * _coef_di_felice(eps, slip, d, rho_f, mu)


@njit(cache=True)
def beta_beetstra(eps, slip, d, rho_f, mu):
    """Beetstra et al. (2007) beta [kg/(m^3 s)] = 18 mu eps (1-eps) F(eps, Re) / d^2."""
    return (1.0 - eps) * _coef_beetstra(eps, slip, d, rho_f, mu)


def drag_law_code(law) -> int:
    """Integer code of a drag law given by name (a DRAG_LAWS key) or by code."""
    if isinstance(law, str):
        try:
            return DRAG_LAWS[law]
        except KeyError:
            raise ValueError(f"unknown drag law {law!r}; known: {', '.join(DRAG_LAWS)}") from None
    if int(law) not in DRAG_LAWS.values():
        raise ValueError(f"unknown drag law code {law!r}; known: {DRAG_LAWS}")
    return int(law)


def terminal_velocity(law, d, rho_p, rho_f, mu, g=9.81) -> float:
    """Terminal fall speed [m/s] of an isolated sphere (eps = 1) under drag law `law`.

    Solves the force balance beta/(1-eps)|_(eps=1)(v) v V_p = (rho_p - rho_f) V_p g, drag
    against weight less buoyancy (the -V_p grad p force in hydrostatic gas), with
    scipy.optimize.brentq. d [m], rho_p, rho_f [kg/m^3], mu [Pa s], g [m/s^2].
    """
    code = drag_law_code(law)
    load = (rho_p - rho_f) * g
    if load <= 0.0:
        raise ValueError(f"particle must be denser than the gas (rho_p={rho_p}, rho_f={rho_f})")

    def balance(v):
        return drag_coefficient_per_volume(code, 1.0, v, d, rho_f, mu) * v - load

    upper = load * d * d / (18.0 * mu)  # Stokes velocity
    while balance(upper) < 0.0:
        upper *= 2.0
    return brentq(balance, 0.0, upper, xtol=1e-15, rtol=1e-13)
