"""Drag laws: hand-computed and published values, limits, regime switches, terminal velocities, the registry."""

import math

import numpy as np
import pytest

from fluidbed.gas.drag import (
    DRAG_LAW_REGISTRY,
    DRAG_LAWS,
    beta,
    beta_beetstra,
    beta_di_felice,
    beta_gidaspow,
    drag_coefficient_per_volume,
    drag_law_code,
    terminal_velocity,
)

D, RHO, MU = 5e-4, 1.2, 1.8e-5  # 0.5 mm sphere in air [m, kg/m^3, Pa s]
G = 9.81
KOCH_HILL, SYAMLAL = DRAG_LAWS["koch_hill"], DRAG_LAWS["syamlal_obrien"]

# beta/(1-eps) at eps = 1, slip = 0 over Stokes' 18 mu / d^2: Dallavalle's C_D Re -> 4.8^2 = 23.04, not 24
STOKES_FACTOR = {"gidaspow": 1.0, "di_felice": 23.04 / 24, "beetstra": 1.0, "koch_hill": 1.0,
                 "syamlal_obrien": 23.04 / 24}


# Values worked by hand (calculator) from the published formulas, d = 0.5 mm, air:
# Ergun eps 0.5, slip 0.3: 150*0.25*1.8e-5/(0.5*2.5e-7) + 1.75*0.5*1.2*0.3/5e-4 = 5400 + 630
# Wen-Yu eps 0.9, slip 0.5: Re = 15, C_D = 1.6*(1 + 0.15*15^0.687) = 3.14243,
#   0.75*C_D*0.9*0.1*1.2*0.5/5e-4 * 0.9^-2.65 = 254.537*1.32209
# Wen-Yu eps 0.95, slip 60: Re = 1900 > 1000, C_D = 0.44
# Di Felice eps 0.6, slip 1: Re = 20, C_D = (0.63 + 4.8/sqrt 20)^2 = 2.90127,
#   chi = 3.7 - 0.65 exp(-(1.5 - log10 20)^2/2) = 3.06274, 0.75*C_D*0.4*1.2/5e-4 * 0.6^-1.06274
# Beetstra eps 0.6, slip 1: Re = 20, F = 11.81264 + 3.89802, 18*1.8e-5*0.6*0.4*F/2.5e-7
@pytest.mark.parametrize(
    "fn, eps, slip, expected",
    [
        (beta_gidaspow, 0.5, 0.3, 6030.0),
        (beta_gidaspow, 0.9, 0.5, 336.510),
        (beta_gidaspow, 0.95, 60.0, 2585.845),
        (beta_di_felice, 0.6, 1.0, 3594.92),
        (beta_beetstra, 0.6, 1.0, 4886.70),
    ],
)
def test_hand_values(fn, eps, slip, expected):
    assert fn(eps, slip, D, RHO, MU) == pytest.approx(expected, rel=2e-5)


def test_dispatcher_matches_laws():
    fns = {"gidaspow": beta_gidaspow, "di_felice": beta_di_felice, "beetstra": beta_beetstra}
    for name, b_fn in fns.items():
        for eps in (0.4, 0.7, 0.85, 0.99):
            for slip in (0.0, 0.05, 2.0):
                assert beta(DRAG_LAWS[name], eps, slip, D, RHO, MU) == pytest.approx(b_fn(eps, slip, D, RHO, MU),
                                                                                    rel=1e-14)
    assert drag_law_code("beetstra") == 2
    with pytest.raises(ValueError, match="unknown drag law 'stokes'; known: gidaspow, di_felice"):
        drag_law_code("stokes")


def test_the_dispatcher_and_the_codes_come_from_the_registry():
    """Code i is the registry's law i; the generated dispatcher calls that law's function (and is cached)."""
    from numba.core.caching import FunctionCache

    assert list(DRAG_LAWS) == [law.name for law in DRAG_LAW_REGISTRY] == list(STOKES_FACTOR)
    assert len({law.coefficient for law in DRAG_LAW_REGISTRY}) == len(DRAG_LAW_REGISTRY)
    for code, law in enumerate(DRAG_LAW_REGISTRY):
        assert drag_law_code(law.name) == drag_law_code(code) == code
        assert law.reference and law.description and "\n" not in law.description
        for eps in (0.4, 0.7, 0.85, 0.99, 1.0):
            for slip in (0.0, 0.05, 2.0):
                coef = drag_coefficient_per_volume(code, eps, slip, D, RHO, MU)
                assert coef == law.coefficient(eps, slip, D, RHO, MU)
                assert beta(code, eps, slip, D, RHO, MU) == pytest.approx((1 - eps) * coef, rel=1e-15)
    with pytest.raises(ValueError, match="unknown drag law code"):
        drag_coefficient_per_volume(len(DRAG_LAW_REGISTRY), 0.5, 0.1, D, RHO, MU)
    with pytest.raises(ValueError):
        drag_law_code(len(DRAG_LAW_REGISTRY))
    assert isinstance(drag_coefficient_per_volume._cache, FunctionCache)


def test_gidaspow_switch_at_0p8():
    # Ergun up to and including 0.8, Wen-Yu just above
    for slip in (1e-4, 0.3, 30.0):
        ergun = 150 * 0.2**2 * MU / (0.8 * D**2) + 1.75 * 0.2 * RHO * slip / D
        assert beta_gidaspow(0.8, slip, D, RHO, MU) == pytest.approx(ergun, rel=1e-12)
        e = 0.8 + 1e-12
        re = e * RHO * slip * D / MU
        cd = 24 / re * (1 + 0.15 * re**0.687) if re < 1000 else 0.44
        wen_yu = 0.75 * cd * e * (1 - e) * RHO * slip / D * e**-2.65
        assert beta_gidaspow(e, slip, D, RHO, MU) == pytest.approx(wen_yu, rel=1e-9)
    # the documented jump: beta(0.8+)/beta(0.8) = 18 * 0.8^-2.65 / 37.5 = 0.867 at Re -> 0 ...
    jump_low = beta_gidaspow(0.8 + 1e-12, 1e-9, D, RHO, MU) / beta_gidaspow(0.8, 1e-9, D, RHO, MU)
    assert jump_low == pytest.approx(18 * 0.8**-2.65 / 37.5, rel=1e-4)
    # ... and tends to 0.44*0.75*0.8*1.806/1.75 = 0.27 at high Re (Re = 2e4 here)
    jump_high = beta_gidaspow(0.8 + 1e-12, 750.0, D, RHO, MU) / beta_gidaspow(0.8, 750.0, D, RHO, MU)
    assert 0.25 < jump_high < 0.29


@pytest.mark.parametrize("slip", [1e-6, 0.01, 0.3, 3.0, 30.0, 100.0])
def test_gidaspow_dilute_limit_is_schiller_naumann(slip):
    vp = math.pi * D**3 / 6
    re = RHO * slip * D / MU
    if re < 1000:
        force = 3 * math.pi * MU * D * slip * (1 + 0.15 * re**0.687)
    else:
        force = 0.44 * 0.5 * RHO * slip**2 * math.pi * D**2 / 4
    assert drag_coefficient_per_volume(0, 1.0, slip, D, RHO, MU) * slip * vp == pytest.approx(force, rel=1e-12)


@pytest.mark.parametrize("law", list(DRAG_LAWS))
def test_finite_at_zero_slip_and_isolated_particle(law):
    code = DRAG_LAWS[law]
    stokes = 18 * MU / D**2  # beta/(1-eps) of Stokes drag, 3 pi mu d / V_p
    assert drag_coefficient_per_volume(code, 1.0, 0.0, D, RHO, MU) == pytest.approx(stokes * STOKES_FACTOR[law],
                                                                                    rel=1e-12)
    assert beta(code, 1.0, 0.7, D, RHO, MU) == 0.0
    for eps in (0.35, 0.6, 0.95):
        assert math.isfinite(drag_coefficient_per_volume(code, eps, 0.0, D, RHO, MU))


def test_beetstra_dense_low_re_is_carman_kozeny():
    # F -> 10 phi / eps^3 (Carman-Kozeny, beta = 180 phi^2 mu / (eps d^2)) up to eps^4 (1 + 1.5 sqrt phi)/(10 phi)
    for eps in (0.36, 0.42):
        phi = 1 - eps
        carman = 180 * phi**2 * MU / (eps * D**2)
        assert beta_beetstra(eps, 1e-8, D, RHO, MU) / carman == pytest.approx(
            1 + eps**4 * (1 + 1.5 * math.sqrt(phi)) / (10 * phi), rel=1e-6
        )
        assert beta_beetstra(eps, 1e-8, D, RHO, MU) == pytest.approx(carman, rel=0.02)


@pytest.mark.parametrize("code", [DRAG_LAWS[law] for law in ("di_felice", "beetstra", "koch_hill", "syamlal_obrien")])
@pytest.mark.parametrize("slip", [0.01, 0.5, 5.0])
def test_smooth_laws_are_continuous_in_eps(code, slip):
    """No jumps beyond the published fits' own (Koch-Hill 0.16 % at phi = 0.1, Syamlal-O'Brien 0.1 % at 0.85)."""
    eps = np.linspace(0.35, 0.99, 1281)
    b = np.array([drag_coefficient_per_volume(code, e, slip, D, RHO, MU) for e in eps])
    assert np.all(np.isfinite(b)) and np.all(b > 0)
    assert np.max(np.abs(np.diff(np.log(b)))) < 0.01  # no jumps on a 5e-4 step in eps
    # continuous into eps = 1 too (Beetstra and Koch-Hill have a sqrt(1 - eps) cusp there, hence the 1e-10)
    at_one = drag_coefficient_per_volume(code, 1.0, slip, D, RHO, MU)
    assert drag_coefficient_per_volume(code, 1.0 - 1e-10, slip, D, RHO, MU) == pytest.approx(at_one, rel=1e-4)


@pytest.mark.parametrize("law", list(DRAG_LAWS))
def test_terminal_velocity_stokes_regime(law):
    d, rho_p = 2e-6, 2500.0  # Re ~ 4e-5
    stokes = (rho_p - RHO) * G * d**2 / (18 * MU)
    v = terminal_velocity(law, d, rho_p, RHO, MU)
    assert v == pytest.approx(stokes / STOKES_FACTOR[law], rel=0.01)


def test_terminal_velocity_moderate_re():
    # 1 mm glass in air: Ar = d^3 rho_f (rho_p - rho_f) g / mu^2 = 90789.7; solving
    # Ar = 18 Re (1 + 0.15 Re^0.687) (Schiller-Naumann force balance) by hand bisection gives
    # Re_t = 455.91, v_t = Re mu / (rho_f d) = 6.8386 m/s
    d, rho_p = 1e-3, 2500.0
    v = terminal_velocity("gidaspow", d, rho_p, RHO, MU)
    assert v == pytest.approx(6.8386, rel=1e-4)
    re = RHO * v * d / MU
    ar = d**3 * RHO * (rho_p - RHO) * G / MU**2
    assert 18 * re * (1 + 0.15 * re**0.687) == pytest.approx(ar, rel=1e-9)
    # the other laws differ but land in the same range
    for law in ("di_felice", "beetstra"):
        assert 0.7 * v < terminal_velocity(law, d, rho_p, RHO, MU) < 1.3 * v


# --- Koch-Hill: Hill, Koch & Ladd (2001) in the form of Benyahia, Syamlal & O'Brien (2006) -----------------


def koch_hill_pieces(phi):
    """(F_0, F_1, F_2, F_3) of Benyahia et al. (2006) at solids fraction 0.01 < phi < 1."""
    w = math.exp(-10 * (0.4 - phi) / phi)
    carman = 10 * phi / (1 - phi) ** 3
    common = 1 + 3 * math.sqrt(phi / 2) + 135 / 64 * phi * math.log(phi)
    if phi < 0.4:
        f0 = (1 - w) * (common + 17.14 * phi) / (1 + 0.681 * phi - 8.48 * phi**2 + 8.16 * phi**3) + w * carman
        f2 = (1 - w) * (common + 17.89 * phi) / (1 + 0.681 * phi - 11.03 * phi**2 + 15.41 * phi**3) + w * carman
    else:
        f0 = f2 = carman
    f1 = math.sqrt(2 / phi) / 40 if phi <= 0.1 else 0.11 + 5.1e-4 * math.exp(11.6 * phi)
    f3 = 0.9351 * phi + 0.03667 if phi < 0.0953 else 0.0673 + 0.212 * phi + 0.0232 / (1 - phi) ** 5
    return f0, f1, f2, f3


def koch_hill_transition(phi):
    """Re_T2, where F_0 + F_1 Re^2 meets F_2 + F_3 Re."""
    f0, f1, f2, f3 = koch_hill_pieces(phi)
    return (f3 + math.sqrt(f3**2 - 4 * f1 * (f0 - f2))) / (2 * f1)


def koch_hill_beta(eps, re):
    """beta = 18 mu eps^2 phi F / d^2 at HKL's Re = eps rho |u-v| d / (2 mu)."""
    phi = 1 - eps
    f0, f1, f2, f3 = koch_hill_pieces(phi)
    f = f0 + f1 * re**2 if re <= koch_hill_transition(phi) else f2 + f3 * re
    return 18 * MU * eps**2 * phi * f / D**2


def koch_hill_slip(eps, re):
    return 2 * MU * re / (eps * RHO * D)


@pytest.mark.parametrize("eps, re, low_re", [(0.45, 20.0, False), (0.7, 0.1, True), (0.7, 30.0, False),
                                             (0.95, 5.0, False), (0.98, 0.02, True)])
def test_koch_hill_is_the_published_formula(eps, re, low_re):
    assert (re <= koch_hill_transition(1 - eps)) == low_re  # both pieces are checked
    slip = koch_hill_slip(eps, re)
    assert beta(KOCH_HILL, eps, slip, D, RHO, MU) == pytest.approx(koch_hill_beta(eps, re), rel=1e-10)


@pytest.mark.parametrize("phi", [0.003, 0.05, 0.2, 0.385, 0.5])
def test_koch_hill_is_continuous_where_its_pieces_meet(phi):
    eps = 1 - phi
    re_t = koch_hill_transition(phi)
    below, above = (beta(KOCH_HILL, eps, koch_hill_slip(eps, re_t * (1 + s)), D, RHO, MU) for s in (-1e-9, 1e-9))
    assert above == pytest.approx(below, rel=1e-8)
    # and the two sides are the two pieces: F_0 + F_1 Re^2 below, F_2 + F_3 Re above
    f0, f1, f2, f3 = koch_hill_pieces(phi)
    for re, f in ((0.5 * re_t, f0 + f1 * (0.5 * re_t) ** 2), (2 * re_t, f2 + f3 * 2 * re_t)):
        coef = drag_coefficient_per_volume(KOCH_HILL, eps, koch_hill_slip(eps, re), D, RHO, MU)
        assert coef == pytest.approx(18 * MU * eps**2 * f / D**2, rel=1e-10)


def test_koch_hill_switches_in_phi():
    """Continuous at phi = 0.4 (w = 1); the published fits jump at phi = 0.1 (F_1) and 0.0953 (F_3)."""
    for slip in (0.0, 0.02, 0.5, 5.0):
        assert beta(KOCH_HILL, 0.6 - 1e-11, slip, D, RHO, MU) == pytest.approx(
            beta(KOCH_HILL, 0.6 + 1e-11, slip, D, RHO, MU), rel=1e-8)
    # F_1 at phi = 0.1: sqrt(2/0.1)/40 below, 0.11 + 5.1e-4 e^1.16 above, in the low-Re piece (Re_T2 = 0.74)
    re = 0.5
    f0 = koch_hill_pieces(0.1)[0]
    f1_below, f1_above = math.sqrt(20) / 40, 0.11 + 5.1e-4 * math.exp(1.16)
    jump = beta(KOCH_HILL, 0.9 - 1e-12, koch_hill_slip(0.9, re), D, RHO, MU) / beta(
        KOCH_HILL, 0.9, koch_hill_slip(0.9, re), D, RHO, MU)
    assert jump == pytest.approx((f0 + f1_above * re**2) / (f0 + f1_below * re**2), rel=1e-9)
    assert -2e-4 < jump - 1 < -1e-5
    # F_3 at phi = 0.0953, in the moderate-Re piece
    re, eps = 50.0, 1 - 0.0953
    f2 = koch_hill_pieces(0.0953)[2]
    f3_below, f3_above = 0.9351 * 0.0953 + 0.03667, 0.0673 + 0.212 * 0.0953 + 0.0232 / eps**5
    jump = beta(KOCH_HILL, eps - 1e-12, koch_hill_slip(eps, re), D, RHO, MU) / beta(
        KOCH_HILL, eps + 1e-12, koch_hill_slip(eps, re), D, RHO, MU)
    assert jump == pytest.approx((f2 + f3_above * re) / (f2 + f3_below * re), rel=1e-9)
    assert -2e-5 < jump - 1 < -5e-6


@pytest.mark.parametrize("re", [0.0, 1e-3, 0.5, 20.0, 500.0])
def test_koch_hill_dilute_limit(re):
    """phi -> 0 continuously to F = 1 + 0.03667 Re (F_0, F_2 -> 1, Re_T2 -> 0), taken at eps = 1."""
    slip = 2 * MU * re / (RHO * D)
    at_one = drag_coefficient_per_volume(KOCH_HILL, 1.0, slip, D, RHO, MU)
    assert at_one == pytest.approx(18 * MU / D**2 * (1 + 0.03667 * re), rel=1e-13)
    for phi, tol in ((1e-12, 1e-5), (1e-8, 1e-3)):  # the sqrt(phi) terms of F_0 and F_2
        near = drag_coefficient_per_volume(KOCH_HILL, 1 - phi, slip / (1 - phi), D, RHO, MU)
        assert near == pytest.approx(at_one, rel=tol)


@pytest.mark.parametrize("eps", [0.36, 0.45, 0.6])
def test_koch_hill_dense_low_re_is_carman_kozeny(eps):
    phi = 1 - eps  # phi >= 0.4: F_0 = 10 phi / eps^3, beta = 180 phi^2 mu / (eps d^2)
    assert beta(KOCH_HILL, eps, 0.0, D, RHO, MU) == pytest.approx(180 * phi**2 * MU / (eps * D**2), rel=1e-12)


def test_koch_hill_terminal_velocity():
    """eps = 1: 18 mu v / d^2 (1 + 0.03667 rho v d / (2 mu)) = (rho_p - rho_f) g, a quadratic in v."""
    for d, rho_p in ((1e-4, 2500.0), (1e-3, 2500.0), (3e-3, 1000.0)):
        a, b, c = 9 * 0.03667 * RHO / d, 18 * MU / d**2, (rho_p - RHO) * G
        expected = (-b + math.sqrt(b * b + 4 * a * c)) / (2 * a)
        assert terminal_velocity("koch_hill", d, rho_p, RHO, MU) == pytest.approx(expected, rel=1e-10)


# --- Syamlal & O'Brien (1987, 1989) ------------------------------------------------------------------------


def syamlal_beta(eps, re_s, b_dense=None):
    """beta = 3/4 eps (1-eps) rho |u-v| C_D(Re_s/V_r) / (V_r^2 d), Re_s = rho |u-v| d / mu (MFiX theory guide).

    b_dense: force B's branch (True: 0.8 eps^1.28, False: eps^2.65) instead of choosing it at eps = 0.85.
    """
    a = eps**4.14
    dense = eps <= 0.85 if b_dense is None else b_dense
    b = 0.8 * eps**1.28 if dense else eps**2.65
    v_r = 0.5 * (a - 0.06 * re_s + math.sqrt((0.06 * re_s) ** 2 + 0.12 * re_s * (2 * b - a) + a**2))
    c_d = (0.63 + 4.8 / math.sqrt(re_s / v_r)) ** 2  # Dallavalle
    slip = re_s * MU / (RHO * D)
    return 0.75 * eps * (1 - eps) * RHO * slip * c_d / (v_r**2 * D)


@pytest.mark.parametrize("eps, re_s", [(0.45, 10.0), (0.8, 50.0), (0.9, 300.0), (0.99, 0.5)])
def test_syamlal_obrien_is_the_published_formula(eps, re_s):
    slip = re_s * MU / (RHO * D)
    assert beta(SYAMLAL, eps, slip, D, RHO, MU) == pytest.approx(syamlal_beta(eps, re_s), rel=1e-10)


def test_syamlal_obrien_switch_at_0p85():
    """B's two branches differ at eps = 0.85 (0.8 0.85^1.28 = 0.64975 against 0.85^2.65 = 0.65007): no jump
    at Re_s -> 0 (V_r = A), the published one above, beta ~ 1/V_r^2 -> 1/B^2 at high Re_s."""
    assert beta(SYAMLAL, 0.85 + 1e-12, 0.0, D, RHO, MU) == pytest.approx(beta(SYAMLAL, 0.85, 0.0, D, RHO, MU),
                                                                         rel=1e-10)
    for re_s in (1.0, 100.0, 1e4):
        slip = re_s * MU / (RHO * D)
        jump = beta(SYAMLAL, 0.85 + 1e-12, slip, D, RHO, MU) / beta(SYAMLAL, 0.85, slip, D, RHO, MU)
        assert jump == pytest.approx(syamlal_beta(0.85, re_s, False) / syamlal_beta(0.85, re_s, True), rel=1e-9)
    assert jump == pytest.approx((0.8 * 0.85**1.28 / 0.85**2.65) ** 2, rel=1e-3)  # Re_s = 1e4: V_r ~ B
    assert -1.1e-3 < jump - 1 < -0.9e-3


@pytest.mark.parametrize("eps", [0.4, 0.6, 0.9, 1.0])
def test_syamlal_obrien_low_re_limit(eps):
    """V_r -> A = eps^4.14 at Re_s -> 0: beta/(1-eps) -> 0.75 * 4.8^2 mu eps / (A d^2) = 17.28 mu eps^-3.14 / d^2."""
    coef = drag_coefficient_per_volume(SYAMLAL, eps, 0.0, D, RHO, MU)
    assert coef == pytest.approx(17.28 * MU * eps**-3.14 / D**2, rel=1e-12)
    slip = 1e-6 * MU / (RHO * D)  # Re_s = 1e-6
    assert drag_coefficient_per_volume(SYAMLAL, eps, slip, D, RHO, MU) == pytest.approx(coef, rel=1e-2)


def test_syamlal_obrien_terminal_velocity():
    """eps = 1 (V_r = 1): 0.75 mu / d^2 (0.63 sqrt(Re) + 4.8)^2 v = (rho_p - rho_f) g, with x = sqrt(Re) the
    quadratic 0.63 x^2 + 4.8 x = sqrt(4 Ar / 3)."""
    for d, rho_p in ((1e-4, 2500.0), (1e-3, 2500.0), (3e-3, 1000.0)):
        ar = d**3 * RHO * (rho_p - RHO) * G / MU**2
        x = (-4.8 + math.sqrt(4.8**2 + 4 * 0.63 * math.sqrt(4 * ar / 3))) / (2 * 0.63)
        assert terminal_velocity("syamlal_obrien", d, rho_p, RHO, MU) == pytest.approx(x * x * MU / (RHO * d),
                                                                                        rel=1e-10)
