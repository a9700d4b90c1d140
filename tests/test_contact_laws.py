"""Contact laws against analytical results, at the default time step a user gets.

Linear and Hertz-Mindlin head-on impacts (restitution, contact duration), conservation of linear and
angular momentum in oblique sphere-sphere impacts, the sliding oblique impact of rigid-body mechanics,
rolling resistance (stopping distance, a sphere at rest stays at rest), overlaps at rest.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fluidbed.dem.contact import (
    CONTACT_LAWS,
    damping_factor,
    effective_modulus,
    hertz_damping_factor,
    steps_per_contact,
)
from fluidbed.dem.system import ContactParameters, DEMSystem

D = 4.0e-3
R = D / 2
RHO = 2600.0
MASS = RHO * math.pi / 6 * D**3
INERTIA = 0.4 * MASS * R**2
NO_GRAVITY = np.zeros(3)
BOX = np.array([0.1, 0.1, 0.1])
PHASES = np.linspace(0.0, 1.0, 5, endpoint=False)
"""where in a step the spheres first touch: the rebound must keep e for each"""


def _head_on(contact: ContactParameters, v: float, phase: float) -> tuple[float, float, DEMSystem]:
    """(rebound ratio, contact duration [s], system) of two equal spheres meeting head-on at closing speed v,
    at the default step; ``phase`` of a step before the first touch they are apart by (1 + phase) v dt."""
    probe = DEMSystem(BOX, np.array([[0.03, 0.05, 0.05], [0.07, 0.05, 0.05]]), R, RHO, contact=contact,
                      gravity=NO_GRAVITY)
    gap = (1.0 + phase) * v * probe.dt
    x = 0.05 - R - 0.5 * gap
    s = DEMSystem(BOX, np.array([[x, 0.05, 0.05], [0.1 - x, 0.05, 0.05]]), R, RHO, contact=contact,
                  gravity=NO_GRAVITY)
    s.vel[0, 0], s.vel[1, 0] = 0.5 * v, -0.5 * v
    touching = 0
    for _ in range(20000):
        s.step()
        apart = s.pos[1, 0] - s.pos[0, 0] - D
        if apart < 0.0:
            touching += 1
        elif touching and apart > 2.0 * v * s.dt:  # past the last step that may still feel the contact
            break
    return (s.vel[1, 0] - s.vel[0, 0]) / v, touching * s.dt, s


@pytest.mark.parametrize("e", [0.1, 0.2, 0.3, 0.5, 0.8, 0.95, 0.99])
def test_linear_restitution_at_the_default_step(e):
    """e within 1 % for every phase of the first touch (the naive dashpot gave -16 % at e = 0.2)."""
    contact = ContactParameters(restitution=e)
    ratios = [_head_on(contact, 1.0, phase)[0] for phase in PHASES]
    assert np.allclose(ratios, e, rtol=0.01, atol=0.0), ratios


def test_step_from_restitution():
    """t_c / 20 where e >= 0.35 or so; 30 alpha(e) steps per t_c below."""
    assert steps_per_contact(0.9, 20.0) == 20.0
    assert steps_per_contact(0.1, 20.0) == pytest.approx(30.0 * damping_factor(0.1))
    assert steps_per_contact(0.1, 20.0) > 34.0
    contact = ContactParameters(restitution=0.9, wall_restitution=(0.9,) * 5 + (0.1,))
    assert contact.steps_per_contact(20.0) == steps_per_contact(0.1, 20.0)


def test_sphere_sphere_impact_conserves_momentum_and_angular_momentum():
    """An oblique, spinning, sliding impact (with rolling resistance): sum of m v and of x m v + I w stay put."""
    contact = ContactParameters(restitution=0.5, friction=0.3, rolling_friction=0.1)
    a = np.array([0.05 - 0.9 * R, 0.05, 0.05 - 0.6 * R])
    s = DEMSystem(BOX, np.array([a - [0.002, 0, 0], [0.05 + 0.9 * R, 0.05, 0.05 + 0.6 * R]]), R, RHO,
                  contact=contact, gravity=NO_GRAVITY)
    s.vel[:] = [[1.0, 0.2, -0.1], [-1.0, -0.1, 0.3]]
    s.omega[:] = [[50.0, -300.0, 20.0], [0.0, 100.0, -40.0]]

    def totals(sys):
        p = np.sum(sys.mass[:, None] * sys.vel, axis=0)
        lever = np.cross(sys.pos, sys.mass[:, None] * sys.vel)
        return p, np.sum(lever + INERTIA * sys.omega, axis=0)

    p0, l0 = totals(s)
    spin_scale = INERTIA * np.abs(s.omega).max()
    contacted = False
    for _ in range(400):
        s.step()
        contacted |= bool(np.abs(s.torque).max() > 0.0)
    p1, l1 = totals(s)
    assert contacted
    assert np.abs(s.omega - [[50.0, -300.0, 20.0], [0.0, 100.0, -40.0]]).max() > 10.0  # the contact spun them
    assert np.abs(p1 - p0).max() < 1e-12 * MASS
    assert np.abs(l1 - l0).max() < 1e-10 * spin_scale


# ------------------------------------------------------------------------------------------ Hertz-Mindlin
def _hertz(e: float, young: float = 1.0e7, v: float = 1.0, **kw) -> ContactParameters:
    return ContactParameters(model="hertz_mindlin", young_modulus=young, poisson_ratio=0.3, impact_velocity=v,
                             restitution=e, wall_restitution=(e,) * 6, **kw)


def test_hertz_contact_duration():
    """Elastic: t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) (2 %), at the default step, at two speeds."""
    for v in (0.5, 2.0):
        contact = _hertz(1.0, v=v)
        ratio, duration, s = _head_on(contact, v, 0.3)
        e_star = effective_modulus(1.0e7, 0.3)
        expected = 2.87 * ((0.5 * MASS) ** 2 / (0.5 * R * e_star**2 * v)) ** 0.2
        assert duration == pytest.approx(expected, rel=0.02)
        assert s.contact_time() == pytest.approx(expected, rel=0.01)
        assert ratio == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("e", [0.3, 0.5, 0.7, 0.9, 0.95])
def test_hertz_restitution_at_the_default_step(e):
    """e within 1 % for every phase and at a speed 4 x the one that set the step."""
    for v in (1.0, 4.0):
        ratios = [_head_on(_hertz(e, v=1.0), v, phase)[0] for phase in PHASES]
        assert np.allclose(ratios, e, rtol=0.01, atol=0.0), (v, ratios)


def test_hertz_damping_factor_against_the_impact_equation():
    """alpha(e) against a numerical solution of the dimensionless Hertz impact with Tsuji's damping,
    x'' = -x^(3/2) - alpha sqrt(3/2) x^(1/4) x', x(0) = 0, x'(0) = 1, rebound -x'(end) = e (1e-6)."""
    def rebound(alpha):
        def rhs(_, y):
            x = max(y[0], 0.0)
            return [y[1], -x**1.5 - alpha * math.sqrt(1.5) * x**0.25 * y[1]]

        def apart(_, y):
            return y[0]

        apart.terminal, apart.direction = True, -1
        sol = solve_ivp(rhs, (0.0, 100.0), [1e-12, 1.0], events=apart, rtol=1e-11, atol=1e-14)
        return -sol.y_events[0][0][1]

    assert hertz_damping_factor(1.0) == 0.0
    for e in (0.1, 0.3, 0.6, 0.9):
        assert rebound(hertz_damping_factor(e)) == pytest.approx(e, rel=1e-6)


@pytest.mark.parametrize("angle", [60.0, 75.0])
def test_hertz_mindlin_sliding_oblique_impact(angle):
    """Above the sliding angle the sphere slides throughout: v_t'/v_t = 1 - mu (1 + e) cot(theta) and
    w' R = 5/2 mu (1 + e) v cos(theta), theta from the wall's normal (Maw, Barber & Fawcett 1976) (1 %).
    E = 1 GPa keeps delta / R below 1.5 %, so that the lever arm R - delta is R to well within that."""
    e, mu, v = 0.8, 0.1, 1.0
    contact = _hertz(e, young=1.0e9, v=v, wall_friction=(mu,) * 6)
    theta = math.radians(angle)
    s = DEMSystem(BOX, np.array([[0.05, 0.05, R + 1e-7]]), R, RHO, contact=contact, gravity=NO_GRAVITY)
    s.vel[0] = [v * math.sin(theta), 0.0, -v * math.cos(theta)]
    for _ in range(5000):
        s.step()
        if s.pos[0, 2] > R + 1e-5:
            break
    vt, vn = v * math.sin(theta), v * math.cos(theta)
    assert s.vel[0, 2] == pytest.approx(e * vn, rel=0.01)
    assert s.vel[0, 0] / vt == pytest.approx(1.0 - mu * (1.0 + e) / math.tan(theta), rel=0.01)
    assert abs(s.omega[0, 1]) * R == pytest.approx(2.5 * mu * (1.0 + e) * vn, rel=0.01)


def test_overlaps_at_rest():
    """A sphere at rest on the floor overlaps it by m g / k (linear) and (3 m g / (4 E* sqrt(R)))^(2/3) (Hertz);
    the floor's load is its weight; two spheres pressed by F: delta = F / k and Hertz with R* = R / 2."""
    weight = MASS * 9.81
    for contact, expected in (
        (ContactParameters(restitution=0.5, wall_restitution=(0.5,) * 6), weight / 800.0),
        (_hertz(0.5), (3.0 * weight / (4.0 * effective_modulus(1.0e7, 0.3) * math.sqrt(R))) ** (2.0 / 3.0)),
    ):
        s = DEMSystem(BOX, np.array([[0.05, 0.05, R]]), R, RHO, contact=contact)
        for _ in range(40):
            s.step(500)
        assert R - s.pos[0, 2] == pytest.approx(expected, rel=1e-3)
        assert s.wall_normal_load(4) == pytest.approx(weight, rel=1e-3)
    assert ContactParameters().overlap_under(2.0, R) == pytest.approx(2.0 / 800.0, rel=1e-9)
    hertz = (3.0 * 2.0 / (4.0 * effective_modulus(1.0e7, 0.3) * math.sqrt(0.5 * R))) ** (2.0 / 3.0)
    assert _hertz(0.5).overlap_under(2.0, R) == pytest.approx(hertz, rel=1e-9)


# ------------------------------------------------------------------------------------------ rolling
@pytest.mark.parametrize("model", list(CONTACT_LAWS))
def test_rolling_sphere_stops_after_the_constant_torque_distance(model):
    """A sphere rolling without slip on the floor at v0 decelerates at 5/7 mu_r g: it stops after
    s = 7 v0^2 / (10 mu_r g) (2 %), and then stays at rest."""
    mu_r, v0 = 0.05, 0.1
    common = dict(restitution=0.5, wall_restitution=(0.5,) * 6, rolling_friction=mu_r)
    contact = ContactParameters(stiffness=2.0e3, **common) if model == "linear" else _hertz(0.5, young=1e7, v=0.1,
                                                                                               rolling_friction=mu_r)
    s = DEMSystem(np.array([0.2, 0.1, 0.1]), np.array([[0.01, 0.05, R]]), R, RHO, contact=contact)
    for _ in range(20):  # come to rest on the floor
        s.step(500)
    s.vel[0] = [v0, 0.0, 0.0]
    s.omega[0] = [0.0, v0 / (R - (R - s.pos[0, 2])), 0.0]
    x0 = s.pos[0, 0]
    stop = 7.0 * v0**2 / (10.0 * mu_r * 9.81)
    steps = int(1.5 * (v0 / (5.0 / 7.0 * mu_r * 9.81)) / s.dt)
    s.step(steps)
    assert s.pos[0, 0] - x0 == pytest.approx(stop, rel=0.02)
    assert abs(s.vel[0, 0]) < 1e-4 * v0
    x1 = s.pos[0, 0]
    s.step(steps // 2)
    assert abs(s.pos[0, 0] - x1) < 1e-6 * stop
    assert np.abs(s.omega[0]).max() * R < 1e-4 * v0


def test_sphere_at_rest_with_rolling_friction_does_not_rock():
    """A settled bed with rolling friction comes to rest and stays there: no chatter of the torque."""
    contact = ContactParameters(restitution=0.5, wall_restitution=(0.5,) * 6, rolling_friction=0.1)
    s = DEMSystem(np.array([0.02, 0.02, 0.04]), np.array([[0.01, 0.01, R]]), R, RHO, contact=contact)
    for _ in range(20):
        s.step(500)
    assert np.abs(s.omega).max() * R < 1e-9
    assert np.abs(s.vel).max() < 1e-9
