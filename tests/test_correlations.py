"""Fluidization correlations: hand-computed values, limits and cross-checks against the drag law."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluidbed import correlations as c
from fluidbed.gas.drag import DRAG_LAWS, beta, terminal_velocity

# the paper's bed (Table 1) with air
D, RHO_P, RHO_F, MU = 0.29e-3, 2610.0, 1.205, 1.8e-5


def test_sphere_volume_and_mass():
    assert c.sphere_volume(2.0) == pytest.approx(4.0 * math.pi / 3.0, rel=1e-15)
    assert c.sphere_mass(2.0, 3.0) == pytest.approx(4.0 * math.pi, rel=1e-15)


def test_archimedes_of_the_paper_glass():
    # 0.29^3 mm^3 * 1.205 * 2608.795 * 9.81 / 1.8e-5^2, by hand: 2321.4
    assert c.archimedes(D, RHO_P, RHO_F, MU) == pytest.approx(2321.37, rel=1e-5)


def test_archimedes_scales_as_d_cubed_and_inverse_mu_squared():
    base = c.archimedes(D, RHO_P, RHO_F, MU)
    assert c.archimedes(2 * D, RHO_P, RHO_F, MU) == pytest.approx(8 * base, rel=1e-12)
    assert c.archimedes(D, RHO_P, RHO_F, 2 * MU) == pytest.approx(base / 4, rel=1e-12)


def test_particle_reynolds():
    # rho U d / mu = 1.205 * 0.322 * 0.29e-3 / 1.8e-5 = 6.2513
    assert c.particle_reynolds(1.0, 0.322, D, RHO_F, MU) == pytest.approx(6.2513, rel=1e-4)
    assert c.particle_reynolds(0.5, -2.0, D, RHO_F, MU) == c.particle_reynolds(0.5, 2.0, D, RHO_F, MU)
    assert c.particle_reynolds(0.5, 2.0, D, RHO_F, MU) == pytest.approx(0.5 * c.particle_reynolds(1.0, 2.0, D, RHO_F, MU))


def test_wen_yu_umf_of_the_paper_glass():
    # the paper's bed: 0.0709 m/s
    assert c.umf_wen_yu(D, RHO_P, RHO_F, MU) == pytest.approx(0.0709, rel=2e-3)


def test_wen_yu_limits():
    # small Ar: Re_mf = 0.0408 Ar / (2 * 33.7) = Ar / 1652; large Ar: Re_mf -> sqrt(0.0408 Ar)
    assert c.reynolds_mf_wen_yu(1e-3) == pytest.approx(1e-3 / 1652.0, rel=1e-3)
    assert c.reynolds_mf_wen_yu(1e12) == pytest.approx(math.sqrt(0.0408e12), rel=1e-3)
    # the Tsuji-like small bed (4 mm, 2700 kg/m^3 in air; cases/tsuji_small.toml): U_mf = 1.77 m/s
    assert c.umf_wen_yu(4e-3, 2700.0, RHO_F, MU) == pytest.approx(1.77, rel=5e-3)


def test_ergun_by_hand():
    # eps 0.4, d 1 mm, U 0.1 m/s: 150*0.36*1.8e-5*0.1/(0.064*1e-6) + 1.75*0.6*1.2*0.01/(0.064*1e-3)
    assert c.ergun_pressure_gradient(0.1, 0.4, 1e-3, 1.2, 1.8e-5) == pytest.approx(1518.75 + 196.875, rel=1e-12)
    # antisymmetric in U
    assert c.ergun_pressure_gradient(-0.1, 0.4, 1e-3, 1.2, 1.8e-5) == pytest.approx(-1715.625, rel=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    u=st.floats(1e-4, 5.0),
    eps=st.floats(0.3, 0.8),
    d=st.floats(1e-5, 1e-2),
    rho_f=st.floats(0.1, 50.0),
    mu=st.floats(1e-6, 1e-2),
)
def test_ergun_matches_the_gidaspow_beta_in_a_fixed_bed(u, eps, d, rho_f, mu):
    # fixed bed: 0 = -eps grad p - beta u_int with u_int = U / eps, so -dp/dz = beta U / eps^2
    b = beta(DRAG_LAWS["gidaspow"], eps, u / eps, d, rho_f, mu)
    assert c.ergun_pressure_gradient(u, eps, d, rho_f, mu) == pytest.approx(b * u / eps**2, rel=1e-10)


def test_bed_pressure_drops_agree():
    area, height, eps = 0.037, 1.0, 0.4
    mass = (1.0 - eps) * RHO_P * area * height
    assert c.bed_weight_pressure_drop(mass, area) == pytest.approx(c.bed_pressure_drop(eps, RHO_P, 0.0, height), rel=1e-12)
    # the paper's bed at solids fraction 0.6: 0.6 * 2610 * 9.81 * 1 = 15 362 Pa
    assert c.bed_pressure_drop(0.4, RHO_P, 0.0, 1.0) == pytest.approx(15362.46, rel=1e-6)
    assert c.bed_pressure_drop(0.4, RHO_P, RHO_F, 1.0) < c.bed_pressure_drop(0.4, RHO_P, 0.0, 1.0)


def test_darton_bubble_diameter():
    # the paper's bed at 0.8 m, porous plate: 0.54 * 0.2511^0.4 * 0.8^0.8 / 9.81^0.2 = 0.1646 m
    # (the experiment's mean is 0.163 m)
    assert c.bubble_diameter_darton(0.322, 0.0709, 0.8) == pytest.approx(0.1646, rel=1e-3)
    base = c.bubble_diameter_darton(0.322, 0.0709, 0.4)
    assert c.bubble_diameter_darton(0.322, 0.0709, 0.8) == pytest.approx(2**0.8 * base, rel=1e-12)
    assert c.bubble_diameter_darton(0.0709 + 2 * 0.2511, 0.0709, 0.4) == pytest.approx(2**0.4 * base, rel=1e-12)
    # an orifice plate with catchment area A0 acts as an extra height h0 = 4 sqrt(A0)
    assert c.bubble_diameter_darton(0.322, 0.0709, 0.4, a0=0.01) == pytest.approx(
        c.bubble_diameter_darton(0.322, 0.0709, 0.8), rel=1e-12
    )
    assert c.bubble_diameter_darton(0.05, 0.0709, 0.8) == 0.0


def test_bubble_rise_velocities():
    db = 0.163
    assert c.bubble_rise_velocity_isolated(db) == pytest.approx(0.711 * math.sqrt(9.81 * db), rel=1e-12)
    assert c.bubble_rise_velocity_isolated(db, two_dimensional=True) == pytest.approx(0.5 * math.sqrt(9.81 * db), rel=1e-12)
    # U0 - U_mf + 0.711 sqrt(g D_b) = 0.2511 + 0.8991 = 1.150 m/s (experiment: 1.09 m/s)
    assert c.bubble_rise_velocity(0.322, 0.0709, db) == pytest.approx(1.150, rel=1e-3)
    assert c.bubble_rise_velocity(0.322, 0.0709, db, two_dimensional=True) == pytest.approx(0.8834, rel=1e-3)


def test_relaxation_times():
    # rho_p d^2 / (18 mu) = 2610 * 0.29e-3^2 / 3.24e-4 = 0.6775 s
    assert c.relaxation_time_stokes(D, RHO_P, MU) == pytest.approx(0.67747, rel=1e-4)
    # in the Stokes regime the drag-law relaxation time is Stokes's
    d = 2e-6
    u_t = terminal_velocity("gidaspow", d, RHO_P, RHO_F, MU)
    assert c.relaxation_time_terminal(u_t, RHO_P, RHO_F) == pytest.approx(c.relaxation_time_stokes(d, RHO_P, MU), rel=1e-3)
    # outside it, drag grows faster than linearly and the particle relaxes faster
    u_t = terminal_velocity("gidaspow", D, RHO_P, RHO_F, MU)
    assert c.relaxation_time_terminal(u_t, RHO_P, RHO_F) < 0.5 * c.relaxation_time_stokes(D, RHO_P, MU)


def test_array_inputs_broadcast():
    d = np.array([D, 4 * D, 16 * D])
    assert c.archimedes(d, RHO_P, RHO_F, MU).shape == (3,)
    assert np.all(np.diff(c.umf_wen_yu(d, RHO_P, RHO_F, MU)) > 0)
