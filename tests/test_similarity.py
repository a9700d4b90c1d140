"""The similarity law: invariants of the virtual bed, Table 2's counts, the cost and the limits."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluidbed.case import case_from_dict
from fluidbed.correlations import archimedes, particle_reynolds, sphere_volume
from fluidbed.gas.drag import DRAG_LAWS, beta, terminal_velocity
from fluidbed.similarity import (
    CELL_MIN_DIAMETERS,
    DEPTH_MIN_DIAMETERS,
    DT_MAX_FRACTION,
    GAS_INERTIA_MAX_FRACTION,
    OVERLAP_MAX_FRACTION,
    format_report,
    limit_warnings,
    nominal_count,
    report,
    scale,
)

PAPER_COUNT = 1_228_800_000


def paper_dict(**particles):
    """The paper's bed (Table 1): 1 m x 0.037 m x 2 m, glass 0.29 mm / 2610 kg/m^3, U0 = 0.322 m/s, in air."""
    return {
        "name": "paper",
        "domain": {"lx": 1.0, "ly": 0.037, "lz": 2.0},
        "particles": {"diameter": 0.29e-3, "density": 2610.0, **(particles or {"bed_height": 1.0})},
        "contact": {"stiffness": 800.0, "restitution": 0.9, "friction": 0.3},
        "gas": {"density": 1.205, "viscosity": 1.8e-5, "u0": 0.322, "nx": 60, "nz": 120, "drag": "gidaspow"},
    }


@pytest.fixture(scope="module")
def paper():
    return case_from_dict(paper_dict())


@pytest.fixture(scope="module")
def paper_nominal():
    return case_from_dict(paper_dict(count=PAPER_COUNT))


def drag_force(law, eps, slip, grad_p, d_drag, d_volume, rho_f, mu):
    """F_D = beta/(1-eps) (u-v) V_p - V_p grad p (paper eq. 10), beta evaluated at d_drag."""
    v_p = sphere_volume(d_volume)
    return beta(law, eps, slip, d_drag, rho_f, mu) / (1.0 - eps) * slip * v_p - v_p * grad_p


# --- the scaled properties -----------------------------------------------------------


def test_fluid_method_scales_the_gas(paper):
    s = scale(paper, 16, method="fluid")
    assert s.diameter == pytest.approx(4.64e-3, rel=1e-12)
    assert s.particle_density == 2610.0
    assert s.gas_density == pytest.approx(19.28, rel=1e-12)
    assert s.gas_viscosity == pytest.approx(4.608e-3, rel=1e-12)
    assert s.drag_diameter == s.diameter
    assert s.u0 == 0.322
    assert s.bed_height == 1.0 and s.count is None


def test_drag_method_keeps_the_gas(paper):
    s = scale(paper, 16, method="drag")
    assert s.diameter == pytest.approx(4.64e-3, rel=1e-12)
    assert (s.gas_density, s.gas_viscosity) == (1.205, 1.8e-5)
    assert s.drag_diameter == 0.29e-3


def test_similarity_table_of_the_case_is_honoured():
    data = paper_dict()
    data["similarity"] = {"K": 16, "method": "drag", "count_mode": "height"}
    s = scale(case_from_dict(data))
    assert (s.K, s.method, s.count_mode) == (16.0, "drag", "height")
    assert scale(case_from_dict(data), K=4).K == 4.0  # an explicit K wins


cases_params = dict(
    d=st.floats(1e-5, 5e-3),
    rho_p=st.floats(500.0, 8000.0),
    rho_f=st.floats(0.1, 10.0),
    mu=st.floats(1e-6, 1e-3),
    slip=st.floats(1e-4, 20.0),
    eps=st.floats(0.36, 0.999),
    K=st.floats(1.0, 64.0),
    grad_p=st.floats(-2e4, 2e4),
    law=st.sampled_from(sorted(DRAG_LAWS)),
)


def generic_case(d, rho_p, rho_f, mu, method):
    return case_from_dict(
        {
            "domain": {"lx": 10.0, "ly": 10.0, "lz": 10.0},
            "particles": {"diameter": d, "density": rho_p, "count": 1_000_000},
            "gas": {"density": rho_f, "viscosity": mu},
            "similarity": {"method": method},
        }
    )


@settings(max_examples=200, deadline=None)
@given(**cases_params)
def test_fluid_method_keeps_re_beta_and_drag_per_real_particle(d, rho_p, rho_f, mu, slip, eps, K, grad_p, law):
    s = scale(generic_case(d, rho_p, rho_f, mu, "fluid"), K)
    code = DRAG_LAWS[law]
    re_o = particle_reynolds(eps, slip, d, rho_f, mu)
    re_l = particle_reynolds(eps, slip, s.drag_diameter, s.gas_density, s.gas_viscosity)
    assert re_l == pytest.approx(re_o, rel=1e-12)
    beta_o = beta(code, eps, slip, d, rho_f, mu)
    beta_l = beta(code, eps, slip, s.drag_diameter, s.gas_density, s.gas_viscosity)
    assert beta_l == pytest.approx(beta_o, rel=1e-9)
    f_o = drag_force(code, eps, slip, grad_p, d, d, rho_f, mu)
    f_l = drag_force(code, eps, slip, grad_p, s.drag_diameter, s.diameter, s.gas_density, s.gas_viscosity)
    assert f_l / K**3 == pytest.approx(f_o, rel=1e-9, abs=1e-12 * abs(f_o) + 1e-300)
    # gravity on the virtual particle is K^3 that on a real one: drag/weight is unchanged
    assert s.particle_mass == pytest.approx(K**3 * rho_p * sphere_volume(d), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(**cases_params)
def test_drag_method_gives_k_cubed_times_the_real_drag(d, rho_p, rho_f, mu, slip, eps, K, grad_p, law):
    s = scale(generic_case(d, rho_p, rho_f, mu, "drag"), K)
    code = DRAG_LAWS[law]
    f_o = drag_force(code, eps, slip, grad_p, d, d, rho_f, mu)
    f_l = drag_force(code, eps, slip, grad_p, s.drag_diameter, s.diameter, s.gas_density, s.gas_viscosity)
    assert f_l == pytest.approx(K**3 * f_o, rel=1e-9, abs=1e-12 * abs(K**3 * f_o) + 1e-300)


@settings(max_examples=100, deadline=None)
@given(d=cases_params["d"], rho_p=cases_params["rho_p"], rho_f=cases_params["rho_f"], mu=cases_params["mu"], K=st.floats(1.0, 16.0))
def test_archimedes_ratio_is_the_density_correction(d, rho_p, rho_f, mu, K):
    s = scale(generic_case(d, rho_p, rho_f, mu, "fluid"), K)
    ratio = archimedes(s.diameter, rho_p, s.gas_density, s.gas_viscosity) / archimedes(d, rho_p, rho_f, mu)
    assert ratio == pytest.approx((rho_p - K * rho_f) / (rho_p - rho_f), rel=1e-10)


def test_archimedes_drops_by_0p7_percent_at_k16(paper):
    s = scale(paper, 16)
    ratio = archimedes(s.diameter, 2610.0, s.gas_density, s.gas_viscosity) / archimedes(0.29e-3, 2610.0, 1.205, 1.8e-5)
    assert 1.0 - ratio == pytest.approx(0.0069, abs=3e-4)


@pytest.mark.parametrize("K, umf", [(1, 0.0709), (4, 0.0708), (16, 0.0705)])
def test_wen_yu_umf_of_the_paper_glass(paper, K, umf):
    q = report(scale(paper, K))["quantities"]["umf"]
    assert q["virtual"] == pytest.approx(umf, rel=0.01)
    assert q["virtual"] == pytest.approx(q["real"], rel=0.01)
    # and tighter than the table's rounding: Wen-Yu gives 0.07093, 0.07084, 0.07045
    assert q["virtual"] == pytest.approx({1: 0.07093, 4: 0.07084, 16: 0.07045}[K], rel=2e-4)


def test_drag_method_keeps_every_hydrodynamic_number(paper):
    q = report(scale(paper, 16, method="drag"))["quantities"]
    for key in ("archimedes", "re_u0", "re_mf", "umf", "terminal_velocity", "relaxation_time_stokes", "relaxation_time_terminal"):
        assert q[key]["virtual"] == pytest.approx(q[key]["real"], rel=1e-9), key


def test_relaxation_time_and_terminal_velocity_under_the_fluid_law(paper):
    q = report(scale(paper, 16))["quantities"]
    assert q["relaxation_time_stokes"]["virtual"] == pytest.approx(q["relaxation_time_stokes"]["real"], rel=1e-12)
    assert q["re_u0"]["virtual"] == pytest.approx(q["re_u0"]["real"], rel=1e-12)
    # unchanged up to the density correction (Ar -0.7 %)
    assert q["terminal_velocity"]["virtual"] == pytest.approx(q["terminal_velocity"]["real"], rel=0.01)
    assert q["terminal_velocity"]["real"] == pytest.approx(terminal_velocity("gidaspow", 0.29e-3, 2610.0, 1.205, 1.8e-5), rel=1e-12)


# --- contact duration and time step --------------------------------------------------


@pytest.mark.parametrize("K, t_c", [(1, 1.43e-5), (4, 1.15e-4), (16, 9.18e-4)])
def test_undamped_contact_durations_of_physics_md(paper, K, t_c):
    assert scale(paper, K).contact_duration_undamped == pytest.approx(t_c, rel=4e-3)


@pytest.mark.parametrize("K", [2.0, 4.0, 16.0, 50.0])
def test_contact_duration_scales_as_k_to_the_1p5(paper, K):
    s1, sk = scale(paper, 1), scale(paper, K)
    assert sk.contact_duration / s1.contact_duration == pytest.approx(K**1.5, rel=1e-3)
    assert sk.contact_duration_undamped / s1.contact_duration_undamped == pytest.approx(K**1.5, rel=1e-3)
    assert sk.dt / s1.dt == pytest.approx(K**1.5, rel=1e-3)


def test_damping_lengthens_the_contact(paper):
    s = scale(paper, 16)
    ln_e = math.log(0.9)
    # t_c = sqrt(m_eff/k) sqrt(pi^2 + ln^2 e)
    assert s.contact_duration / s.contact_duration_undamped == pytest.approx(math.sqrt(1 + ln_e**2 / math.pi**2), rel=1e-12)


def test_default_time_step(paper):
    s = scale(paper, 16)
    assert s.dt == s.dt_default == pytest.approx(s.contact_duration / 20, rel=1e-12)
    data = paper_dict()
    data["particles"]["diameter_spread"] = 0.2
    spread = scale(case_from_dict(data), 16)
    # the smallest pair, d (1 - 0.2), has the shortest contact: t_c * 0.8^1.5
    assert spread.dt_default == pytest.approx(s.contact_duration * 0.8**1.5 / 20, rel=1e-12)
    data = paper_dict()
    data["time"] = {"dt": 1e-5}
    assert scale(case_from_dict(data), 16).dt == 1e-5


# --- particle counts --------------------------------------------------------------------


@pytest.mark.parametrize("K, count", [(1, PAPER_COUNT), (4, 19_200_000), (16, 300_000)])
def test_table_2_counts_in_nominal_mode(paper_nominal, K, count):
    s = scale(paper_nominal, K, count_mode="nominal")
    assert s.count == count and isinstance(s.count, int)
    assert s.bed_height is None


def test_nominal_count_rounds_to_nearest():
    assert nominal_count(PAPER_COUNT, 16.0) == 300_000
    assert nominal_count(10, 2.0) == 1  # 1.25
    assert nominal_count(12, 2.0) == 2  # 1.5, halves up
    assert nominal_count(13, 2.0) == 2  # 1.625
    assert nominal_count(1000, 3.0) == 37  # 37.04
    assert nominal_count(10**18 + 1, 1.0) == 10**18 + 1  # exact, no float round-off


def test_count_modes(paper, paper_nominal):
    with pytest.raises(ValueError, match="nominal"):
        scale(paper, 4, count_mode="nominal")
    # a case with a count only keeps its solids mass in height mode too
    assert scale(paper_nominal, 4, count_mode="height").count == 19_200_000
    with pytest.raises(ValueError, match="no virtual particle"):
        scale(case_from_dict(paper_dict(count=3)), 2)


def test_height_mode_count_estimate(paper):
    q = report(scale(paper, 16))["quantities"]["count"]
    # 0.6 * 1 * 0.037 * 1 / (pi/6 * 4.64e-3^3) = 424 424 (the paper's nominal 300 000 means a solids fraction of 0.42)
    assert q["virtual"] == pytest.approx(424_424, abs=1)
    assert q["real"] / q["virtual"] == pytest.approx(16**3, rel=3e-6)  # both rounded to integers
    assert "estimate" in q["note"]


def test_bad_arguments(paper):
    for kwargs in ({"K": 0.5}, {"K": float("nan")}, {"K": 2000.0}, {"K": 4, "method": "coarse"}, {"K": 4, "count_mode": "mass"}):
        with pytest.raises(ValueError):
            scale(paper, **kwargs)
    with pytest.raises(ValueError, match="domain.ly"):
        scale(paper, 200)  # 58 mm particles in a 37 mm slab


# --- cost ---------------------------------------------------------------------------------


def test_cost_and_load_ratio(paper_nominal):
    rep = report(scale(paper_nominal, 16, count_mode="nominal"), dem_throughput=1e6)
    q = rep["quantities"]
    assert q["load_ratio_ideal"]["virtual"] == pytest.approx(16**-4.5, rel=1e-12)
    assert 1 / q["load_ratio_ideal"]["virtual"] == pytest.approx(262_144, rel=1e-9)
    s = scale(paper_nominal, 16, count_mode="nominal")
    assert q["cost_per_second"]["virtual"] == pytest.approx(300_000 / s.dt / 1e6, rel=1e-12)
    # Table 2's counts are exact powers: the estimated ratio is the ideal one
    assert q["cost_ratio"]["virtual"] == pytest.approx(16**-4.5, rel=1e-3)
    half = report(scale(paper_nominal, 16, count_mode="nominal"), dem_throughput=2e6)["quantities"]
    assert half["cost_per_second"]["virtual"] == pytest.approx(q["cost_per_second"]["virtual"] / 2, rel=1e-12)
    with pytest.raises(ValueError):
        report(s, dem_throughput=0.0)


# --- limits and warnings ----------------------------------------------------------------


def test_geometry_ratios_of_the_paper_bed(paper):
    q = report(scale(paper, 16))["quantities"]
    assert q["depth_over_d"]["virtual"] == pytest.approx(0.037 / 4.64e-3, rel=1e-12)  # 8 in docs/physics.md §3
    assert q["depth_over_d"]["real"] == pytest.approx(127.6, rel=1e-3)
    assert q["cell_x_over_d"]["virtual"] == pytest.approx(1.0 / 60 / 4.64e-3, rel=1e-12)
    assert q["cell_z_over_d"]["virtual"] == pytest.approx(2.0 / 120 / 4.64e-3, rel=1e-12)


def test_overlap_estimate_of_the_paper_bed(paper):
    # delta/d = 0.6 rho_p g H d / k = 0.0891 at K = 16 ("~9 %"); the estimate itself is only good to
    # a factor of order one, the test pins the formula to 1 %
    rep = report(scale(paper, 16))
    assert rep["quantities"]["overlap_over_d"]["virtual"] == pytest.approx(0.0891, rel=0.01)
    assert rep["quantities"]["overlap_over_d"]["real"] == pytest.approx(0.0891 / 16, rel=0.01)
    assert not any("overlap" in w for w in rep["warnings"])
    assert any("bed depth / d = 7.97" in w for w in rep["warnings"])
    rep32 = report(scale(paper, 32))
    assert rep32["quantities"]["overlap_over_d"]["virtual"] == pytest.approx(0.178, rel=0.01)
    assert any("overlap / d = 0.178" in w for w in rep32["warnings"])
    assert any("cell size / d = 1.8" in w for w in rep32["warnings"])


def test_overlap_estimate_in_nominal_mode_uses_the_bed_weight(paper_nominal):
    # 300 000 particles of 4.64 mm over 1 x 0.037 m^2: sigma = N m g / A
    s = scale(paper_nominal, 16, count_mode="nominal")
    sigma = 300_000 * s.particle_mass * 9.81 / 0.037
    q = report(s)["quantities"]["overlap_over_d"]
    assert q["virtual"] == pytest.approx(sigma * s.diameter / 800.0, rel=1e-12)


def test_warnings_fire_exactly_at_their_thresholds():
    at = (CELL_MIN_DIAMETERS, DEPTH_MIN_DIAMETERS, OVERLAP_MAX_FRACTION, DT_MAX_FRACTION, GAS_INERTIA_MAX_FRACTION)
    assert limit_warnings(*at) == []
    beyond = (
        math.nextafter(CELL_MIN_DIAMETERS, 0.0),
        math.nextafter(DEPTH_MIN_DIAMETERS, 0.0),
        math.nextafter(OVERLAP_MAX_FRACTION, 1.0),
        math.nextafter(DT_MAX_FRACTION, 1.0),
        math.nextafter(GAS_INERTIA_MAX_FRACTION, 1.0),
    )
    names = ("cell size / d", "bed depth / d", "overlap / d", "time step / contact duration",
             "gas dynamic pressure / bed weight per area")
    for i, name in enumerate(names):
        args = list(at)
        args[i] = beyond[i]
        w = limit_warnings(*args)
        assert len(w) == 1 and w[0].startswith(name)
    assert len(limit_warnings(*beyond)) == 5
    assert limit_warnings(*beyond[:3], None)[-1].startswith("overlap")
    assert limit_warnings(*beyond[:4], None)[-1].startswith("time step")


@pytest.mark.parametrize("method, factor", [("fluid", 16.0), ("drag", 1.0)])
def test_gas_dynamic_pressure_grows_by_k_under_the_fluid_law_only(paper, method, factor):
    """rho_f U0^2 / sigma: 1.205 x 0.322^2 / (0.6 x 2610 x 9.81 x 1 m) = 8.2e-6 for the real paper bed."""
    q = report(scale(paper, 16, method=method))["quantities"]["gas_inertia"]
    assert q["real"] == pytest.approx(1.205 * 0.322**2 / (0.6 * 2610 * 9.81 * 1.0), rel=1e-9)
    assert q["virtual"] == pytest.approx(factor * q["real"], rel=1e-5)  # counts are rounded: sigma to ~1e-7


def test_report_warnings_at_exact_thresholds():
    d = 2.0**-10  # exact binary numbers so that the ratios are exactly 3 and 10
    data = {
        "domain": {"lx": 3 * d * 16, "ly": 10 * d, "lz": 0.5},
        "particles": {"diameter": d, "density": 2500.0, "bed_height": 0.1},
        "gas": {"u0": 1.0, "nx": 16, "nz": 10},
    }
    rep = report(scale(case_from_dict(data), 1))
    assert rep["quantities"]["cell_x_over_d"]["virtual"] == 3.0
    assert rep["quantities"]["depth_over_d"]["virtual"] == 10.0
    assert rep["warnings"] == []
    data["domain"]["ly"] = math.nextafter(10 * d, 0.0)
    data["domain"]["lx"] = math.nextafter(3 * d * 16, 0.0)
    names = [w.split(" =")[0] for w in report(scale(case_from_dict(data), 1))["warnings"]]
    assert names == ["cell size / d", "bed depth / d"]
    data["gas"]["enabled"] = False  # no gas, no cells to resolve
    names = [w.split(" =")[0] for w in report(scale(case_from_dict(data), 1))["warnings"]]
    assert names == ["bed depth / d"]


def test_time_step_warning_for_a_set_step():
    data = paper_dict()
    data["time"] = {"dt": 2e-4}
    rep = report(scale(case_from_dict(data), 16))
    assert any(w.startswith("time step / contact duration = 0.218") for w in rep["warnings"])


# --- the report as data and as text -------------------------------------------------------


def _plain(obj):
    if isinstance(obj, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in obj.items())
    if isinstance(obj, list):
        return all(_plain(v) for v in obj)
    return type(obj) in (int, float, str)


@pytest.mark.parametrize("method", ["fluid", "drag"])
@pytest.mark.parametrize("mode", ["height", "nominal"])
def test_report_is_json_ready(paper_nominal, method, mode):
    rep = report(scale(paper_nominal, 16, method=method, count_mode=mode))
    assert _plain(rep)
    assert json.loads(json.dumps(rep, allow_nan=False)) == rep
    assert isinstance(rep["quantities"]["count"]["virtual"], int)
    for q in rep["quantities"].values():
        assert set(q) == {"label", "unit", "real", "virtual", "note"}


def test_format_report(paper):
    text = format_report(report(scale(paper, 16)))
    lines = text.splitlines()
    assert "K = 16" in lines[0] and "fluid" in lines[0]
    header = lines[2].split()
    assert header[:4] == ["quantity", "unit", "real", "virtual"]
    row = next(line for line in lines if line.startswith("gas viscosity"))
    assert "1.8e-05" in row and "0.004608" in row
    assert "1,738,442,611" in text and "424,424" in text
    assert lines[-1].startswith("warning: bed depth / d")
