"""The 3-D bed study (examples/validation/bed3d/run.py) end to end on a small column of the same glass and K."""

import json

import pytest

from fluidbed.case import case_from_dict, load_case
from small_cases import example_study


@pytest.fixture(scope="module")
def study():
    return example_study("bed3d")


def test_the_case_file_is_the_issues_bed(study):
    c = load_case(study.CASE_FILE)
    assert (c.domain.lx, c.domain.ly, c.particles.bed_height) == (0.3, 0.3, 0.5)
    assert (c.particles.diameter, c.particles.density, c.gas.u0, c.similarity.K) == (0.29e-3, 2610.0, 0.322, 32.0)
    assert c.gas.ny > 1 and c.domain.lx / c.gas.nx >= 3 * 32 * c.particles.diameter  # cells >= 3 d


def test_study_runs_and_reports_a_small_column(study, tmp_path, monkeypatch):
    """0.12 m x 0.12 m, static bed 0.15 m, 4 x 4 x 17 cells: the bed bubbles, carries its weight, and the report
    holds every table and figure."""
    monkeypatch.setenv("FLUIDBED_CACHE", str(tmp_path / "cache"))
    data = json.loads(load_case(study.CASE_FILE).model_dump_json())
    data["domain"].update(lx=0.12, ly=0.12, lz=0.5)
    data["particles"].update(bed_height=0.15)
    data["gas"].update(nx=4, ny=4, nz=17)
    data["time"].update(settle_time=0.1, particle_frame_interval=0.2)
    out = tmp_path / "report"
    r = study.study(case_from_dict(data), tmp_path / "run", out, t_end=0.6, t_start=0.2, command="test", progress=False)
    a = r["analysis"]
    assert r["run"]["action"] == "ran" and a["t_end"] == pytest.approx(0.6, abs=0.021)
    assert a["pressure_drop_ratio"] == pytest.approx(1.0, abs=0.1)
    assert a["tracks"] > 0 and 0.15 < a["mean_bed_height"] < 0.5
    assert len(a["diameter_profile"]) == int(-(-a["mean_bed_height"] // study.HEIGHT_BIN))
    text = (out / "README.md").read_text(encoding="utf-8")
    assert "| D_b / Darton" in text and "| u_b / Davidson–Harrison" in text and "Cost:" in text
    assert all((out / f).stat().st_size > 1000 for f in r["figures"])
    assert json.loads((out / "results.json").read_text())["analysis"]["u_mf"] == pytest.approx(0.0709, rel=0.01)
