"""``fluidbed validate paper``: the tables, the cost from the run's legs, resuming, and the whole pipeline."""

import json
import sys

import numpy as np
import pytest

from small_cases import small_case_dict

from fluidbed.case import CaseError, case_differences, case_from_dict, load_embedded
from fluidbed.cli import main
from fluidbed.correlations import bubble_diameter_darton, umf_wen_yu
from fluidbed.io.run_folder import RunFolder, RunFolderBusy
from fluidbed.analysis.synthetic import disc_field, grid_centres, write_frames_h5
from fluidbed.studies.paper import (
    CASE_NAME,
    SENSITIVITY_SETTLE,
    table2,
    table3,
    validate_paper,
)

def leg(kind, t_start, t_end, wall_s, end, bed_wall_s=0.0, **extra):
    """A line of legs.jsonl (:mod:`fluidbed.io.run_folder`)."""
    return {"kind": kind, "date": "2026-12-13T00:29:54+00:00", "end_date": "2026-12-13T01:30:35+00:00",
            "t_start": t_start, "t_end": t_end, "wall_s": wall_s, "bed_wall_s": bed_wall_s, "dem_steps": 1000,
            "particles": 58771, "particle_steps_per_s": None if wall_s is None else 58771 * 1000 / wall_s,
            "end": end, "device": "cpu", "fluidbed_version": "0.1.0", **extra}


TWO_LEGS = [leg("run", 0.0, 2.5, 3600.0, "interrupted", bed_wall_s=41.0), leg("resume", 2.5, 7.5, 5400.5, "finished")]


def write_legs(run, legs):
    (run / RunFolder.LEGS).write_text("".join(json.dumps(x) + "\n" for x in legs))


def test_table3_error_against_the_experiment_and_the_verdict():
    rows = {r["quantity"]: r for r in table3({
        "mean_diameter": 0.1467, "mean_diameter_se": 0.004, "mean_rise_velocity": 1.3,
        "mean_rise_velocity_se": 0.05, "frequency": 2.5, "frequency_se": 0.3, "count": 42})}
    d, u, f = rows["mean_diameter"], rows["mean_rise_velocity"], rows["frequency"]
    assert (d["experiment"], d["paper_K4"], d["paper_K16"]) == (0.163, 0.152, 0.148)
    assert d["error_percent"] == pytest.approx(-10.0, abs=1e-9) and d["within"]
    assert u["error_percent"] == pytest.approx(100 * (1.3 - 1.09) / 1.09) and not u["within"]
    assert f["error_percent"] == 0.0 and f["within"] and f["count"] == 42 and f["stderr"] == 0.3
    none = table3(None)
    assert all(r["value"] is None and r["error_percent"] is None and not r["within"] for r in none)


def test_measured_cost_sums_the_legs_and_leaves_out_the_bed(tmp_path):
    write_legs(tmp_path, TWO_LEGS)
    cost = RunFolder(tmp_path).cost()
    assert [leg["end"] for leg in cost["legs"]] == ["interrupted", "finished"]
    assert cost["wall_s"] == pytest.approx(9000.5)
    assert cost["simulated_s"] == pytest.approx(7.5)
    assert cost["wall_per_simulated_s"] == pytest.approx(9000.5 / 7.5)
    assert cost["bed_wall_s"] == 41.0 and cost["open_legs"] == 0
    write_legs(tmp_path, [*TWO_LEGS, leg("resume", 7.5, None, None, "running")])
    killed = RunFolder(tmp_path).cost()
    assert killed["open_legs"] == 1 and killed["wall_s"] == cost["wall_s"]


def test_table2_has_the_paper_counts_and_the_measured_cost_at_the_run_K():
    rows = {r["K"]: r for r in table2(load_embedded(CASE_NAME), 16.0, 1234.0)}
    assert sorted(rows) == [1, 4, 8, 16, 32]
    assert rows[16]["count_nominal"] == 300_000 and rows[4]["count_nominal"] == 19_200_000
    assert rows[16]["paper_load"] == 1 / 150_000 and rows[4]["paper_load"] == 1 / 388 and rows[8]["paper_load"] is None
    assert rows[4]["ideal_load"] == pytest.approx(1 / 512)
    assert rows[16]["measured_wall_per_simulated_s"] == 1234.0 and rows[4]["measured_wall_per_simulated_s"] is None
    assert rows[16]["measured_load"] == pytest.approx(1234.0 / rows[1]["estimated_wall_per_simulated_s"])
    assert rows[32]["count"] < rows[16]["count"] / 7  # N ~ K^-3


def test_case_differences_name_the_keys_and_ignore_t_end_and_device():
    a = case_from_dict(small_case_dict())
    b = case_from_dict(dict(small_case_dict(contact={"stiffness": 1600.0}, time={"t_end": 9.0}), device="cuda"))
    assert case_differences(a, b) == [("contact.stiffness", 800.0, 1600.0)]


def test_run_resume_skip_and_a_different_case(tmp_path):
    case = case_from_dict(small_case_dict(time={"settle_time": 0.05, "particle_frame_interval": 0.02}))
    run, out = tmp_path / "run", tmp_path / "report"
    kw = dict(t_start=0.02, height=0.05, min_diameter=0.0, progress=False, command="fluidbed validate paper --test")
    first = validate_paper(case, run, out, t_end=0.06, **kw)
    assert first["run"]["action"] == "ran" and first["run"]["time"] == pytest.approx(0.06, abs=1e-3)
    readme = (out / "README.md").read_text()
    assert "`fluidbed validate paper --test`" in readme
    assert "| mean bubble diameter [m] | 0.163 | 0.152 | 0.148 |" in readme
    assert "| mean rise velocity [m/s] | 1.09 | 1.15 | 1.24 |" in readme
    assert "| bubble frequency [1/(s m)] | 2.5 | 2.62 | 2.75 |" in readme
    results = json.loads((out / "results.json").read_text())
    for rows in results["table3"].values():
        for r in rows:
            if r["value"] is not None:
                assert r["error_percent"] == pytest.approx(100 * (r["value"] - r["experiment"]) / r["experiment"])
    assert results["case"]["particles"] == 300
    assert results["pressure"]["bed_weight"] > 0

    (out / "discussion.md").write_text("Hand-written: the bed is tiny.\n")
    second = validate_paper(case, run, out, t_end=0.1, **kw)
    assert second["run"]["action"] == "resumed" and second["run"]["time"] > first["run"]["time"] + 0.03
    assert len(second["cost"]["legs"]) == 2
    assert second["cost"]["simulated_s"] == pytest.approx(second["run"]["time"], abs=1e-6)
    assert "## Discussion\n\nHand-written: the bed is tiny." in (out / "README.md").read_text()
    assert validate_paper(case, run, out, t_end=0.1, **kw)["run"]["action"] == "none"

    other = case_from_dict(small_case_dict(contact={"stiffness": 1600.0}))
    with pytest.raises(CaseError, match=r"contact\.stiffness = 800\.0 in the run, 1600\.0 requested"):
        validate_paper(other, run, out, t_end=0.2, **kw)


def _synthetic_paper_run(run, case, pressure_drop=15000.0, weight=15500.0, t0=0.0, speed=1.0, legs=TWO_LEGS):
    """A run folder of ``case`` from ``t0`` to ``t0`` + 6 s whose gas frames hold one bubble of 0.15 m rising at
    ``speed`` [m/s] every 0.5 s."""
    x_c, z_c, _, _ = grid_centres(case.domain.lx, case.domain.lz, case.gas.nx, case.gas.nz)
    t = t0 + 0.01 * np.arange(1, 601)
    births = t0 + 1.05 + 0.5 * np.arange(9)
    eps = np.stack([disc_field(x_c, z_c, [(0.5, 0.4 + speed * (ti - b), 0.15) for b in births
                                          if 0 <= speed * (ti - b) <= 0.6],
                               bed_height=1.15, edge=0.02) for ti in t])  # a ramp: centroids move smoothly
    write_frames_h5(run, x_c, z_c, gas_time=t, eps=eps, bed_time=t, pressure_drop=np.full(t.size, pressure_drop),
                    bed_height=np.full(t.size, 1.1), case=case.model_dump(), depth=case.domain.ly)
    RunFolder(run).write_case(case)
    (run / "summary.json").write_text(json.dumps({"time": t0 + 6.0, "particles": 12345, "dt": 1e-4,
                                                  "bed_weight_pressure_drop_Pa": weight}))
    write_legs(run, legs)


def test_sensitivity_runs_are_reported_beside_the_run(tmp_path):
    """A branch at the run's end whose bubbles rise at 1.3 m/s instead of 1 m/s: its row shows 1.3, the run's
    rows 1.0 (whole window and the window of the same length before the branch point)."""
    case = load_embedded(CASE_NAME)
    run, branch, out = tmp_path / "run", tmp_path / "wall0", tmp_path / "report"
    _synthetic_paper_run(run, case)
    legs = [leg("branch", 6.0000123, 12.0, 3600.0, "finished", source=str(run),
                changes=[["walls.friction", 0.3, 0.0]])]
    _synthetic_paper_run(branch, case, t0=6.0, speed=1.3, legs=legs)
    results = validate_paper(case, run, out, analyze_only=True, t_start=1.0, sensitivity_runs=[branch],
                             progress=False)
    sens = results["sensitivity"]
    row = sens["branches"][0]
    assert row["changes"] == "walls.friction 0.3 -> 0.0" and row["t_branch"] == 6.0000123  # the checkpoint's time
    assert row["t_start"] == pytest.approx(6.0 + SENSITIVITY_SETTLE, abs=1e-4)
    assert row["bubbles"]["0.8"]["mean_rise_velocity"] == pytest.approx(1.3, rel=0.05)
    assert row["cost"]["wall_per_simulated_s"] == pytest.approx(600.0, rel=1e-5)
    ref = sens["reference"]
    assert ref["t_start"] == pytest.approx(6.0 - (12.0 - 8.0), abs=1e-4) and ref["t_end"] == 6.0
    assert ref["bubbles"]["0.8"]["mean_rise_velocity"] == pytest.approx(1.0, rel=0.05)
    assert results["bubbles"]["0.8"]["mean_rise_velocity"] == pytest.approx(1.0, rel=0.05)
    readme = (out / "README.md").read_text()
    assert "## Sensitivity runs: branches of this run" in readme
    assert f"| `{branch}` | walls.friction 0.3 -> 0.0 | 8–12 | {row['bubbles']['0.8']['count']} |" in readme

    with pytest.raises(CaseError, match="not a branch of a run"):
        validate_paper(case, run, out, analyze_only=True, t_start=1.0, sensitivity_runs=[run])
    write_legs(branch, [dict(legs[0], source=str(tmp_path / "elsewhere"))])
    with pytest.raises(CaseError, match="not of the validation run"):
        validate_paper(case, run, out, analyze_only=True, t_start=1.0, sensitivity_runs=[branch])


def test_analyze_only_on_a_synthetic_bed_of_known_bubbles(tmp_path, monkeypatch, capsys):
    case = load_embedded(CASE_NAME)
    run, out = tmp_path / "run", tmp_path / "report"
    _synthetic_paper_run(run, case)
    args = ["validate", "paper", "--runs", str(run), "-o", str(out), "--analyze-only", "--t-start", "1", "-q"]
    monkeypatch.setattr(sys, "argv", ["fluidbed", *args])
    assert main(args) == 0
    results = json.loads((out / "results.json").read_text())
    b = results["bubbles"]["0.8"]
    assert b["count"] == 9  # every bubble crosses 0.8 m once, after t_start
    assert b["mean_diameter"] == pytest.approx(0.15, rel=0.1)
    assert b["mean_rise_velocity"] == pytest.approx(1.0, rel=0.1)
    rows = {r["quantity"]: r for r in results["table3"]["0.8"]}
    assert rows["frequency"]["value"] == pytest.approx(9 / (b["duration"] * 1.0))
    for r in rows.values():
        assert r["error_percent"] == pytest.approx(100 * (r["value"] - r["experiment"]) / r["experiment"])
        assert r["within"] == (abs(r["error_percent"]) <= 15.0)
    x = results["cross_checks"]
    u_mf = umf_wen_yu(0.29e-3, 2610.0, 1.205, 1.8e-5)
    assert x["u_mf_wen_yu"] == pytest.approx(u_mf)
    assert x["darton_diameter"] == pytest.approx(bubble_diameter_darton(0.322, u_mf, 0.8))
    assert results["pressure"]["ratio"] == pytest.approx(15000.0 / 15500.0)
    assert results["cost"]["wall_per_simulated_s"] == pytest.approx(9000.5 / 7.5)
    readme = (out / "README.md").read_text()
    assert "Made by `fluidbed validate paper " + " ".join(args[2:]) + "`" in readme
    assert "analysis/void_fraction_series.png" in readme and "| 16 | 4.64 |" in readme
    assert "mean bubble diameter" in capsys.readouterr().out
    assert results["settings"]["velocity_window"] == 2 and "(`--velocity-window 2`; 1 is the paper's" in readme
    # the paper's single-step centroid method: the bubbles rise at 1 m/s, measured either way
    single = tmp_path / "single"
    assert main([*args[:4], "-o", str(single), *args[6:], "--velocity-window", "1"]) == 0
    one = json.loads((single / "results.json").read_text())
    assert one["settings"]["velocity_window"] == 1
    assert one["bubbles"]["0.8"]["mean_rise_velocity"] == pytest.approx(1.0, rel=0.1)
    assert "over the one frame step of the crossing (the paper's method" in (single / "README.md").read_text()
    assert main([*args, "--velocity-window", "0"]) == 2
    assert "--velocity-window = 0: out of range (allowed: a whole number of gas frames >= 1)" in capsys.readouterr().err

    assert main(["validate", "paper", "--runs", str(run), "-o", str(out), "--analyze-only",
                 "--set", "contact.stiffness=1600"]) == 2
    assert "contact.stiffness = 800.0 in the run, 1600.0 requested" in capsys.readouterr().err
    with RunFolder(run).lock():  # another process working in the folder
        with pytest.raises(RunFolderBusy):
            validate_paper(case, run, out, analyze_only=True, t_start=1.0)


def test_a_folder_that_is_not_a_run(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("x")
    with pytest.raises(FileNotFoundError, match="not a fluidbed run folder"):
        RunFolder(tmp_path / "run").check_case(load_embedded(CASE_NAME))


def test_a_signal_during_the_run_gives_128_plus_its_number_and_no_report(tmp_path, monkeypatch, capsys):
    import fluidbed.runner as runner

    monkeypatch.setattr(runner, "run_case", lambda *a, **k: {"time": 0.5, "finished": False, "stopped_by": "SIGTERM"})
    out = tmp_path / "report"
    assert main(["validate", "paper", "--runs", str(tmp_path / "run"), "-o", str(out), "-q"]) == 128 + 15
    assert "stopped by a signal (SIGTERM) at t = 0.5 s" in capsys.readouterr().err
    assert not out.exists()
