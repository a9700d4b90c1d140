"""Case files: every class of bad input gives one line naming the key, the value and the allowed range.

Also: the pre-run checks that depend on the scale factor (time step, particles that fit), and a
hypothesis fuzz of random TOML documents through the loader: only CaseError may escape.
"""

import json
import math
import re
import string

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fluidbed.case import Case, CaseError, case_from_dict, embedded_cases, load_case, load_embedded, resolve_case
from fluidbed.checks import lattice_capacity, preflight
from fluidbed.dem.fill import FillError, lattice_fill
from fluidbed.similarity import scale
from small_cases import small_case_dict as base


def error_of(data) -> str:
    with pytest.raises(CaseError) as info:
        case_from_dict(data)
    return str(info.value)


def test_the_base_case_and_the_embedded_cases_are_valid():
    assert case_from_dict(base()).particles.count == 300
    names = embedded_cases()
    assert "tsuji_small" in names and "dem_settle" in names
    for name in names:
        preflight(load_embedded(name))


# --- non-physical values: key, value and allowed range on one line -----------------------------

BAD_VALUES = [
    # (table, key, value, words that the line must hold)
    ("particles", "diameter", 0.0, ["particles.diameter = 0.0", "out of range", "> 0", "in m"]),
    ("particles", "diameter", -4e-3, ["particles.diameter = -0.004", "> 0"]),
    ("particles", "density", 0.0, ["particles.density = 0.0", "> 0", "kg/m^3"]),
    ("particles", "density", -2500.0, ["particles.density = -2500.0", "> 0"]),
    ("contact", "restitution", 0.0, ["contact.restitution = 0.0", "> 0 and <= 1"]),
    ("contact", "restitution", 1.2, ["contact.restitution = 1.2", "> 0 and <= 1"]),
    ("walls", "restitution", 1.5, ["walls.restitution = 1.5", "> 0 and <= 1"]),
    ("contact", "friction", -0.1, ["contact.friction = -0.1", ">= 0"]),
    ("walls", "friction", -0.3, ["walls.friction = -0.3", ">= 0"]),
    ("similarity", "K", 0.5, ["similarity.K = 0.5", ">= 1 and <= 1000"]),
    ("gas", "u0", -1.0, ["gas.u0 = -1.0", ">= 0", "m/s"]),
    ("gas", "nz", 1, ["gas.nz = 1", ">= 2"]),
    ("gas", "smoothing_length", -1e-3, ["gas.smoothing_length = -0.001", ">= 0", "in m"]),
    ("gas", "distributor_pressure_drop", 0.0, ["gas.distributor_pressure_drop = 0.0", "> 0", "Pa"]),
    ("time", "dt", -1e-5, ["time.dt = -1e-05", "> 0"]),
    ("time", "t_end", float("inf"), ["time.t_end = inf", "not a finite number", "> 0"]),
    ("output", "checkpoint_minutes", float("nan"), ["output.checkpoint_minutes = nan", "finite"]),
]


@pytest.mark.parametrize("table, key, value, words", BAD_VALUES, ids=[f"{t}.{k}={v}" for t, k, v, _ in BAD_VALUES])
def test_non_physical_values(table, key, value, words):
    message = error_of(base(**{table: {key: value}}))
    assert "\n" not in message
    for w in words:
        assert w in message, message


def test_a_wall_override_is_checked_too():
    message = error_of(base(walls={"left": {"restitution": 0.0}}))
    assert message.startswith("walls.left.restitution = 0.0: out of range (allowed: a number > 0 and <= 1)")


# --- wrong types -----------------------------------------------------------------------------

WRONG_TYPES = [
    ("particles", "diameter", "4 mm", "particles.diameter = '4 mm': not a number (allowed: a number > 0"),
    ("particles", "diameter", True, "particles.diameter = true: not a number"),
    ("particles", "count", 300.5, "particles.count = 300.5: not an integer (allowed: an integer >= 1"),
    ("particles", "count", "300", "particles.count = '300': not an integer"),
    ("gas", "enabled", 1, "gas.enabled = 1: not true or false"),
    ("gas", "drag", "ergun", "gas.drag = 'ergun': not a drag law (allowed: one of 'gidaspow', 'di_felice', "
                             "'beetstra', 'koch_hill', 'syamlal_obrien')"),
    ("gas", "drag", "Koch_Hil", "gas.drag = 'Koch_Hil': not a drag law; did you mean 'koch_hill'? (allowed: one of"),
    ("gas", "drag", 3, "gas.drag = 3: not a string"),
    ("gas", "jets", 3, "gas.jets = 3: not a list (allowed: a list of tables)"),
    ("domain", "lx", {"value": 1}, "domain.lx = a table: not a number"),
]


@pytest.mark.parametrize("table, key, value, start", WRONG_TYPES, ids=[f"{t}.{k}" for t, k, _, _ in WRONG_TYPES])
def test_wrong_types(table, key, value, start):
    message = error_of(base(**{table: {key: value}}))
    assert "\n" not in message
    assert message.startswith(start), message


def test_every_registered_drag_law_is_a_valid_gas_drag():
    """gas.drag takes the registry's names: a law added to DRAG_LAW_REGISTRY needs no change here."""
    from fluidbed.gas.drag import DRAG_LAW_REGISTRY

    for law in DRAG_LAW_REGISTRY:
        assert case_from_dict(base(gas={"drag": law.name})).gas.drag == law.name
    assert Case.model_fields["gas"].default.drag == "gidaspow"


def test_a_table_given_a_value():
    assert error_of({**base(), "gas": 5}) == "gas = 5: not a table"


# --- unknown and missing keys ----------------------------------------------------------------


def test_unknown_key_names_the_nearest_and_the_missing_twin_is_not_reported():
    data = base()
    data["particles"] = {"diamter": 4e-3, "density": 2500.0, "count": 300}
    message = error_of(data)
    assert "\n" not in message  # the typo is one problem, not 'unknown' plus 'missing'
    assert message.startswith("particles.diamter: unknown key; did you mean 'particles.diameter'?")
    assert "valid keys in [particles]: diameter, diameter_spread, density" in message


def test_unknown_table_at_the_top_level():
    data = base()
    data["partcles"] = data.pop("particles")
    message = error_of(data)
    assert message.startswith("partcles: unknown key; did you mean 'particles'?")
    assert "\n" not in message


def test_unknown_key_in_a_list_item_and_no_near_name():
    message = error_of(base(gas={"jets": [{"x_mn": 0.0, "x_max": 0.05, "velocity": 3.0}]}))
    assert message.startswith("gas.jets[0].x_mn: unknown key; did you mean 'gas.jets[0].x_min'?")
    message = error_of(base(time={"wibble": 1}))
    assert message.startswith("time.wibble: unknown key (valid keys in [time]: t_end, dt")


def test_missing_keys_and_the_count_or_height_rule():
    data = base()
    del data["domain"]["lz"]
    assert error_of(data) == ("domain.lz: required key is missing, total height, z [m] "
                              "(allowed: a number > 0 and <= 1000, in m)")
    data = base()
    del data["particles"]["count"]
    assert error_of(data) == "particles: give exactly one of 'count' or 'bed_height', got neither"
    assert "got both" in error_of(base(particles={"bed_height": 0.05}))


def test_several_problems_give_one_line_each():
    lines = error_of(base(particles={"diameter": -1.0, "density": 0.0}, gas={"u0": -1.0})).splitlines()
    assert [ln.split(" =")[0] for ln in lines] == ["particles.diameter", "particles.density", "gas.u0"]


def test_geometry_rules():
    assert error_of(base(particles={"diameter": 0.02})).startswith("domain.ly: 0.012 m is not larger than")
    assert "must be below domain.lz" in error_of(base(particles={"count": None, "bed_height": 0.3}))
    message = error_of(base(gas={"jets": [{"x_min": 0.0, "x_max": 0.005, "velocity": 5.0}]}))  # centres 6.25 mm on
    assert message.startswith("gas.jets[0]: [0.0, 0.005] m holds no gas cell centre")
    message = error_of(base(gas={"jets": [{"x_min": 0.02, "x_max": 0.01, "velocity": 5.0}]}))
    assert "x_max = 0.01 m must exceed x_min = 0.02 m" in message
    assert error_of({**base(), "name": "two words"}).startswith("name = 'two words': not a valid name")


# --- reading files -----------------------------------------------------------------------------


def test_case_files_that_cannot_be_read(tmp_path):
    with pytest.raises(CaseError, match=r"missing\.toml: cannot read the case file \(No such file"):
        load_case(tmp_path / "missing.toml")
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes('name = "b\xe9d"\n'.encode("latin-1"))
    with pytest.raises(CaseError, match="is not UTF-8 text"):
        load_case(latin1)
    broken = tmp_path / "broken.toml"
    broken.write_text("[domain\nlx = 1\n")
    with pytest.raises(CaseError, match=r"broken\.toml: not valid TOML \(.*line 1"):
        load_case(broken)
    with pytest.raises(CaseError, match="no embedded case named 'tsuji_smal'; did you mean 'tsuji_small'"):
        resolve_case("tsuji_smal")


# --- checks at the scale that runs ---------------------------------------------------------------


def test_time_step_above_the_stable_limit():
    scaled = preflight(case_from_dict(base()))
    t_c = scaled.contact_duration  # no spread: the smallest pair is the pair
    ok = case_from_dict(base(time={"dt": 0.999 * t_c / 5}))
    preflight(ok)
    bad = case_from_dict(base(time={"dt": 1.01 * t_c / 5}))
    with pytest.raises(CaseError) as info:
        preflight(bad)
    message = str(info.value)
    assert message.startswith(f"time.dt = {1.01 * t_c / 5:g} s: above the stable limit t_c/5 = ")
    assert f"(allowed: > 0 and <= {t_c / 5:.4g} s)" in message
    # the same dt is fine for particles 2 times larger (t_c grows as K^1.5)
    preflight(case_from_dict(base(time={"dt": 1.01 * t_c / 5}, domain={"ly": 0.02})), K=2.0)


def test_time_step_limit_agrees_with_the_dem_engine():
    """The pre-run check rejects what DEMSystem would reject when it is built."""
    from fluidbed.similarity import contact_parameters
    from fluidbed.dem.system import DEMSystem, TimeStepError

    scaled = preflight(case_from_dict(base()))
    limit = scaled.contact_duration / 5
    pos = np.array([[0.01, 0.006, 0.01], [0.03, 0.006, 0.01]])
    DEMSystem(np.array([0.05, 0.012, 0.2]), pos, 2e-3, 2500.0, contact=contact_parameters(scaled.case), dt=0.999 * limit)
    with pytest.raises(TimeStepError):
        DEMSystem(np.array([0.05, 0.012, 0.2]), pos, 2e-3, 2500.0, contact=contact_parameters(scaled.case), dt=1.01 * limit)


def test_a_spring_too_soft_for_the_virtual_bed_names_the_fix():
    """The paper's bed at K = 40 with the unscaled spring: fluidbed scale estimates an overlap of 0.22 d, the
    settled bed overlaps more than the 0.3 d at which a run stops; refused before filling, with the keys and
    values that pass (and a time step like the old one)."""
    paper = load_embedded("paper_pseudo2d")
    preflight(paper, K=16)  # the paper's own scale: 0.089 d
    with pytest.raises(CaseError) as info:
        preflight(paper, K=40)
    message = str(info.value)
    assert "\n" not in message
    m = re.fullmatch(r"contact\.stiffness = 800 N/m: too soft for the virtual bed at K = 40: the overlap at the "
                     r"bottom of the static bed is estimated at 0\.223 d, .* \(allowed: contact\.stiffness > "
                     r"(\S+) N/m\); e\.g\. --set contact\.stiffness=(\S+) --set time\.steps_per_contact=(\S+) "
                     r"\(estimated overlap (\S+) d\)", message)
    assert m, message
    k_min, k_fix, steps = float(m[1]), float(m[2]), float(m[3])
    assert k_min == pytest.approx(800 * 0.2228 / 0.15, rel=0.01)
    assert 1.5 * k_min <= k_fix < 1.6 * k_min and float(m[4]) <= 0.1  # to the warning's 0.1 d, rounded up
    data = json.loads(paper.model_dump_json())
    data["contact"]["stiffness"], data["time"]["steps_per_contact"] = k_fix, steps
    fixed = preflight(case_from_dict(data), K=40)  # passes
    assert fixed.dt == pytest.approx(scale(paper, K=40).dt, rel=0.05)  # about the step of the soft spring
    # a set time step that the stiffer spring makes unstable is named too
    data = json.loads(paper.model_dump_json())
    data["time"]["dt"] = 7e-4
    with pytest.raises(CaseError, match=r"e\.g\. --set contact\.stiffness=1800 --set time\.dt=0\.00024 "):
        preflight(case_from_dict(data), K=40)


def test_u0_relative_to_umf():
    from fluidbed.case import editable
    from fluidbed.correlations import umf_wen_yu

    u_mf = float(umf_wen_yu(4e-3, 2500.0, 1.205, 1.8e-5))
    data = base(gas={"u0_over_umf": 1.5})
    del data["gas"]["u0"]
    case = case_from_dict(data)
    assert case.gas.u0 == pytest.approx(1.5 * u_mf, rel=1e-12) and case.gas.u0_over_umf == 1.5
    dump = json.loads(case.model_dump_json())
    assert case_from_dict(dump).gas.u0 == case.gas.u0  # the resolved case, with both, reads back
    dump["particles"]["density"] = 5000.0  # a change to U_mf: the ratio holds once the derived u0 is dropped
    with pytest.raises(CaseError, match=r"^gas\.u0 = .* m/s and gas\.u0_over_umf = 1\.5: give one of them \(U_mf "):
        case_from_dict(json.loads(json.dumps(dump)))
    heavier = case_from_dict(editable(dump))
    assert heavier.gas.u0 == pytest.approx(1.5 * float(umf_wen_yu(4e-3, 5000.0, 1.205, 1.8e-5)), rel=1e-12)
    del data["gas"]["u0_over_umf"]
    plate = dict(data, gas=dict(data["gas"], u0=0.0, distributor_pressure_drop=50.0))
    assert "gas.distributor_pressure_drop = 50.0 Pa needs gas.u0 > 0" in error_of(plate)
    data["gas"]["u0_over_umf"] = 90.0
    with pytest.raises(CaseError, match=r"gas\.u0_over_umf = 90\.0: gives u0 = 153\.1 m/s .*allowed: u0 <= 100 m/s"):
        case_from_dict(data)


def test_a_case_warns_when_its_gas_cannot_fluidize_the_bed():
    from fluidbed.similarity import fluidization_warning, report

    u_mf = report(scale(case_from_dict(base())))["quantities"]["umf"]["virtual"]
    assert fluidization_warning(scale(case_from_dict(base(gas={"u0": 1.001 * u_mf})))) is None
    below = scale(case_from_dict(base(gas={"u0": 0.5 * u_mf})))
    assert fluidization_warning(below).startswith("U0 / U_mf = 0.5 < 1")
    assert fluidization_warning(below) in report(below)["warnings"]
    jets = base(gas={"u0": 0.5 * u_mf, "jets": [{"x_min": 0.0, "x_max": 0.02, "velocity": 2 * u_mf}]})
    assert fluidization_warning(scale(case_from_dict(jets))) is None  # the jets fluidize it
    assert fluidization_warning(scale(case_from_dict(base(gas={"u0": 0.0, "enabled": False})))) is None


def test_particles_that_do_not_fit_the_domain():
    per_layer, layers = lattice_capacity((0.05, 0.012, 0.2), 4e-3)
    capacity = per_layer * layers
    preflight(case_from_dict(base(particles={"count": capacity})))
    with pytest.raises(CaseError) as info:
        preflight(case_from_dict(base(particles={"count": capacity + 1})))
    message = str(info.value)
    assert message.startswith(f"particles.count = {capacity + 1}: {capacity + 1:,} virtual particles of 0.004 m "
                              "do not fit the domain")
    assert f"(allowed: at most {capacity:,} virtual particles)" in message
    # in height mode: a bed height whose filling needs more than the box holds
    with pytest.raises(CaseError, match=r"^particles.bed_height = 0.19 m: filling it takes .*allowed: bed_height <= "):
        preflight(case_from_dict(base(particles={"count": None, "bed_height": 0.19})))


def test_a_box_too_narrow_for_the_filling():
    with pytest.raises(CaseError, match=r"^domain.ly = 0.0041 m: too narrow .*allowed: > 0.00416 m"):
        preflight(case_from_dict(base(domain={"ly": 0.0041})))


@settings(max_examples=150, deadline=None)
@given(d=st.floats(1e-4, 1e-2), sides=st.tuples(*[st.floats(1.0, 25.0)] * 3))
def test_lattice_capacity_is_what_lattice_fill_fills(d, sides):
    box = np.array(sides) * d
    per_layer, layers = lattice_capacity(box, d)
    capacity = per_layer * layers

    def fits(n):
        try:
            lattice_fill(box, n, d, np.random.default_rng(0))
            return True
        except FillError:
            return False

    if capacity:
        assert fits(capacity)
    assert not fits(capacity + 1)


# --- fuzz: random TOML documents, only CaseError escapes -------------------------------------------

KEYS = sorted({name for model in (Case, *[f.annotation for f in Case.model_fields.values()
                                          if isinstance(f.annotation, type)])
               for name in getattr(model, "model_fields", {})} | {"x_min", "x_max", "velocity", "K", "lid"})
scalars = st.one_of(
    st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
    st.floats(1e-6, 10.0), st.text(max_size=8), st.sampled_from(["linear", "gidaspow", "no-slip", "fluid", "nominal"]),
)
names = st.one_of(st.sampled_from(KEYS), st.text(string.ascii_letters + "_", min_size=1, max_size=10))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(names, inner, max_size=4)), max_leaves=12)
tables = st.dictionaries(names, values, max_size=6)


TABLE_KEYS = {name: sorted(f.annotation.model_fields) for name, f in Case.model_fields.items()
              if isinstance(f.annotation, type) and hasattr(f.annotation, "model_fields")}
near_valid = st.one_of(st.floats(-1.0, 2.0), st.floats(1e-4, 0.5), st.integers(-5, 5000), st.booleans(), scalars)


@st.composite
def mutated_bases(draw):
    """The valid base case with a few of its real keys set to random values (mostly near-valid ones)."""
    data = base()
    for _ in range(draw(st.integers(1, 3))):
        table = draw(st.sampled_from(sorted(TABLE_KEYS)))
        key = draw(st.sampled_from(TABLE_KEYS[table]) | names)
        data.setdefault(table, {})[key] = draw(near_valid | values)
    return data


documents = st.one_of(st.dictionaries(names, st.one_of(values, tables), max_size=8), mutated_bases())


def _strip_none(x):
    if isinstance(x, dict):
        return {k: _strip_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_strip_none(v) for v in x if v is not None]
    return x


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=documents)
def test_fuzz_random_toml_documents(tmp_path_factory, doc):
    try:
        text = tomli_w.dumps(_strip_none(doc))
    except (TypeError, ValueError):  # a document TOML cannot hold (e.g. mixed arrays in old tomli-w)
        return
    path = tmp_path_factory.mktemp("fuzz") / "case.toml"
    path.write_text(text, encoding="utf-8")
    try:
        case = load_case(path)
    except CaseError as exc:
        assert str(exc) and all(line.strip() for line in str(exc).splitlines())
        return
    try:
        preflight(case)
    except CaseError as exc:
        assert str(exc)


@settings(max_examples=200, deadline=None)
@given(text=st.text(alphabet=string.printable + "é[]=\"'", max_size=200) | st.binary(max_size=100))
def test_fuzz_random_text(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "case.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    try:
        load_case(path)
    except CaseError:
        pass


def test_extreme_numbers_do_not_crash_the_checks():
    for particles in ({"diameter": 1e-300}, {"diameter": 0.99}, {"count": 10**15}, {"density": 1e5}):
        try:
            preflight(case_from_dict(base(particles=particles)))
        except CaseError:
            pass
    assert math.isfinite(preflight(case_from_dict(base())).dt)
