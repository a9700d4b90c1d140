"""The packed-branch fit dP = aU + bU^2, its U_mf, and power laws (:mod:`fluidbed.analysis.fits`)."""

import math

import numpy as np
import pytest

from fluidbed.analysis.fits import fit_packed_branch, fit_power_law, umf_from_fit


def test_packed_branch_fit_recovers_ergun_form_and_umf():
    a, b = 500.0, 300.0
    u = np.array([0.1, 0.2, 0.3])
    fa, fb = fit_packed_branch(u, a * u + b * u**2)
    assert (fa, fb) == pytest.approx((a, b), rel=1e-10)
    weight = 356.0
    umf = umf_from_fit(fa, fb, weight)
    assert a * umf + b * umf**2 == pytest.approx(weight, rel=1e-12)
    assert umf > 0


def test_umf_from_fit_linear_and_none():
    assert umf_from_fit(100.0, 0.0, 50.0) == pytest.approx(0.5)
    assert math.isnan(umf_from_fit(-1.0, -1.0, 10.0))  # never reaches the weight
    # a slightly negative curvature still crosses: the first crossing
    u = umf_from_fit(1000.0, -10.0, 300.0)
    assert 1000.0 * u - 10.0 * u * u == pytest.approx(300.0)
    assert u < 1.0


def test_fit_packed_branch_needs_two_points():
    with pytest.raises(ValueError):
        fit_packed_branch([0.1], [1.0])


def test_power_law_fit():
    K = np.array([1.0, 2.0, 4.0])
    p, c = fit_power_law(K, 300.0 * K**-4.5)
    assert p == pytest.approx(-4.5)
    assert c == pytest.approx(300.0)
    with pytest.raises(ValueError):
        fit_power_law([2.0, 2.0], [1.0, 2.0])
