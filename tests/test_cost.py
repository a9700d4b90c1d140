"""The cost model (:mod:`fluidbed.cost`): wall time per step against N, and loads extrapolated to other K."""

import numpy as np
import pytest

from fluidbed.cost import extrapolate_cost, fit_step_cost
from fluidbed.studies.similarity import similarity_case


def test_step_cost_fit():
    n = np.array([160.0, 1280.0, 10240.0])
    a, b = fit_step_cost(n, 2e-4 + 5e-7 * n)
    assert (a, b) == pytest.approx((2e-4, 5e-7), rel=1e-8)
    a, b = fit_step_cost(n, 5e-7 * n - 1e-5)  # negative overhead is clipped
    assert a == 0.0 and b > 0


def test_extrapolated_loads_fall_as_k_to_the_minus_4_5_at_constant_cost():
    case = similarity_case(1.0, "fluid", 1.2)
    rows = extrapolate_cost(case, (1, 2, 4), 1.0e6, (2e-4, 5e-7))
    assert [r["count"] for r in rows] == [10_240, 1_280, 160]
    for r in rows:
        assert r["load_constant_s"] == pytest.approx(r["count"] / r["dt"] / 1.0e6)
        assert r["load_constant_ratio"] == pytest.approx(r["K"] ** -4.5, rel=1e-9)
        assert r["load_overhead_s"] == pytest.approx((2e-4 + 5e-7 * r["count"]) / r["dt"])
        assert r["load_overhead_ratio"] >= r["load_constant_ratio"] * (1 - 1e-12)
    assert "load_overhead_s" not in extrapolate_cost(case, (1,), 1.0e6)[0]
