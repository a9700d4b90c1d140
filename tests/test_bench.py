"""`fluidbed bench bed`: the coupled bed timed end to end from a developed state, its split and its checks."""

import json

import pytest
import tomli_w

from fluidbed.cli import main
from small_cases import small_case_dict


@pytest.fixture
def case_file(tmp_path, monkeypatch):
    monkeypatch.setenv("FLUIDBED_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "small.toml"
    path.write_text(tomli_w.dumps(small_case_dict(time={"frame_interval": 0.01, "particle_frame_interval": 0.02})))
    return path


def test_bench_bed_times_the_developed_bed_and_splits_the_time(case_file, capsys):
    assert main(["bench", "bed", str(case_file), "--develop", "0.03", "--t", "0.03", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["n_particles"] == 300 and r["t_start_s"] >= 0.03
    assert r["simulated_s"] == pytest.approx(0.03, abs=r["dt_dem_s"])  # the run stops on its DEM step
    assert r["particle_steps_per_s"] == pytest.approx(r["n_particles"] * r["dem_steps"] / r["wall_s"], rel=1e-12)
    # the parts are measured inside the run: they cover most of its wall time and never more than it
    measured = sum(v for k, v in r["split"].items() if k != "other") * r["simulated_s"]
    assert 0.8 * r["wall_s"] < measured <= r["wall_s"] * (1 + 1e-9)
    assert r["split"]["pairs"] > 0 and r["split"]["gas"] > 0 and r["split"]["output"] > 0
    assert r["dem_steps_per_gas_step"] == pytest.approx(r["dem_steps"] / r["gas_steps"])
    assert r["rebuilds"] == 0 or r["steps_per_rebuild"] == pytest.approx(r["dem_steps"] / r["rebuilds"])
    # the rebuilds' parts are timed inside the rebuilds (tests/test_dem.py): together no more than they
    assert sum(r["rebuild_split"].values()) <= r["split"]["rebuild"] * (1 + 1e-9)
    assert 0 < r["contacts_per_particle"] <= r["list_entries_per_particle"]
    q = r["speed_quantiles_m_s"]
    assert 0 <= q["0.5"] <= q["0.9"] <= q["0.99"] <= q["1.0"]
    # a second call starts from the cached developed state: the same start, the same first steps
    assert main(["bench", "bed", str(case_file), "--develop", "0.03", "--t", "0.03", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["t_start_s"] == r["t_start_s"] and again["dem_steps"] == r["dem_steps"]


@pytest.mark.parametrize("args, message", [
    (["--t", "0"], "--t = 0.0: out of range"),
    (["--t", "nan"], "--t = nan: out of range"),
    (["--develop", "-1"], "--develop = -1.0: out of range"),
    (["--width", "2"], "--width = 2.0: out of range"),
    (["--from", "somewhere", "--K", "4"], "--from: --K cannot be given with --from"),
])
def test_bench_bed_refuses_bad_options(case_file, capsys, args, message):
    assert main(["bench", "bed", str(case_file), *args] if args[0] != "--from" else ["bench", "bed", *args]) == 2
    assert message in capsys.readouterr().err
