"""The van Wachem study (examples/validation/vanwachem/run.py) end to end on a tiny bed of the same box:
run, report, continue, analyse again, and a fresh run of a changed case in the sensitivity table."""

import json

import pytest

from fluidbed.case import case_from_dict, load_case
from fluidbed.runner import branch_run
from small_cases import example_study


@pytest.fixture(scope="module")
def vw():
    return example_study("vanwachem")


def _tiny(vw, drag="di_felice"):
    """The study's case with 1400 spheres of 3 mm (a static bed 4.6 cm high) in the same box cut to 0.15 m."""
    data = json.loads(load_case(vw.CASE_FILE).model_dump_json())
    data["domain"]["lz"] = 0.15
    data["particles"].update(diameter=3e-3, count=1400)
    data["gas"].update(nz=30, u0=1.6, drag=drag)
    data["time"].update(settle_time=0.05, particle_frame_interval=0.2)
    return case_from_dict(data)


def test_the_case_file_is_the_issues_bed(vw):
    c = load_case(vw.CASE_FILE)
    assert (c.domain.lx, c.domain.ly, c.domain.lz) == (0.09, 0.008, 0.3)
    assert (c.particles.count, c.particles.diameter, c.particles.density) == (17562, 1.545e-3, 1150.0)
    assert (c.contact.stiffness, c.contact.restitution, c.contact.friction) == (200.0, 0.9, 0.3)
    assert (c.walls.restitution, c.walls.friction) == (0.9, 0.3)
    assert (c.gas.density, c.gas.viscosity, c.gas.u0, c.gas.drag, c.gas.nx, c.gas.nz) == (
        1.28, 1.7e-5, 0.9, "di_felice", 18, 60)
    assert c.similarity.K == 1.0 and c.similarity.count_mode == "nominal"


def test_study_runs_reports_continues_and_compares_a_changed_case(vw, tmp_path, monkeypatch):
    monkeypatch.setenv("FLUIDBED_CACHE", str(tmp_path / "cache"))
    case, run, out = _tiny(vw), tmp_path / "run", tmp_path / "report"
    r = vw.study(case, run, out, t_end=0.4, t_start=0.2, command="test", progress=False)
    a = r["analysis"]
    assert r["run"]["action"] == "ran" and a["t_end"] == pytest.approx(0.4, abs=1e-3)
    assert a["window"] == pytest.approx(0.2, abs=0.011)
    # a fluidized bed carries its weight: the mean ΔP within 15 % of it even this early
    assert a["pressure_drop_ratio"] == pytest.approx(1.0, abs=0.15)
    assert a["net_bed_weight"] == pytest.approx(a["bed_weight"] * (1 - 1.28 / 1150.0))
    # the probe at 45 mm sits inside the bed: a pressure below ΔP and above 0, and particles around it
    assert 0.0 < a["pressure_mean"] < a["mean_pressure_drop"] and a["void_fraction_mean"] < 0.9
    assert 0.02 < a["mean_bed_height"] < 0.15
    # Lethe's bed height, the highest particle's top, from the particle frames (every 0.2 s here): above the bed
    assert a["highest_top_frames"] >= 1 and a["bed_height_min"] <= a["highest_top_mean"] < 0.15
    text = (out / "README.md").read_text(encoding="utf-8")
    assert "**A short run: simulated to t = 0.4 s" in text and "| dominant frequency of the pressure at 45 mm" in text
    # the case line names the gas condition of the front/back walls as run
    assert "no gas friction on the front/back walls" in text and "Hele-Shaw, 12" not in text
    with_friction = vw.readme({**r, "case": {**r["case"], "wall_friction": True}})
    assert "the gas's friction on the front/back walls (Hele-Shaw" in with_friction
    assert all((out / f).stat().st_size > 1000 for f in r["figures"])
    # the running frequency: windows of half this short record, slid by a fifth of a window
    rf = a["running_frequency"]
    assert rf["window"] == pytest.approx(0.5 * a["window"], rel=1e-6) and rf["step"] == pytest.approx(0.2 * rf["window"])
    assert len(rf["pressure"]["t_mid"]) == len(rf["pressure"]["f"]) >= 5 and "frequency_in_time.png" in r["figures"]
    assert json.loads((out / "results.json").read_text(encoding="utf-8"))["analysis"]["pressure_std"] == a["pressure_std"]
    # a branch from the 0.4 s checkpoint goes on beside the run, which is then continued to the same end
    data = json.loads(case.model_dump_json())
    data["contact"]["rolling_friction"] = 0.025
    rolling = tmp_path / "rolling"
    branch_run(run, case_from_dict(data), rolling, t_end=0.5, progress=False, figures=False)
    # the same call continues the run; --analyze-only gives the same numbers
    longer = vw.study(case, run, out, t_end=0.5, t_start=0.2, progress=False)
    assert longer["run"]["action"] == "resumed" and longer["analysis"]["t_end"] == pytest.approx(0.5, abs=1e-3)
    again = vw.study(case, run, out, t_start=0.2, analyze_only=True)
    assert again["analysis"]["pressure_std"] == longer["analysis"]["pressure_std"]
    # a fresh run of a changed case (the same packed bed: a gas key): its changes named in the sensitivity table
    changed, other = _tiny(vw, drag="gidaspow"), tmp_path / "gidaspow"
    vw.study(changed, other, tmp_path / "gidaspow_report", t_end=0.3, t_start=0.2, progress=False)
    both = vw.study(case, run, out, t_start=0.2, analyze_only=True, sensitivity=[str(other)])
    row = both["sensitivity"][0]
    assert row["kind"] == "fresh run" and row["changes"] == "gas.drag = 'gidaspow'"
    assert "| `" + str(other) + "` | gas.drag = 'gidaspow' |" in (out / "README.md").read_text(encoding="utf-8")
    # the branch beside the run's own numbers over the same window (its branch point + SETTLE to the end)
    monkeypatch.setattr(vw, "SETTLE", 0.05)
    beside = vw.study(case, run, out, t_start=0.2, analyze_only=True, sensitivity=[str(rolling)])
    (branch,), (same,) = beside["sensitivity"], beside["same_window"]
    assert branch["kind"].startswith("branch of") and branch["changes"] == "contact.rolling_friction 0.0 -> 0.025"
    assert same["t_start"] == branch["t_start"] == pytest.approx(0.45, abs=1e-3)
    assert same["t_end"] == branch["t_end"] == pytest.approx(0.5, abs=1e-3)
    assert "| — (this study's run, the branches' window) | 0.45–0.5 |" in (out / "README.md").read_text(encoding="utf-8")
    assert same["pressure_std"] == vw.study(case, run, tmp_path / "window", t_start=same["t_start"],
                                            analyze_only=True)["analysis"]["pressure_std"]
    # another case in the study's folder is refused, naming the key
    with pytest.raises(ValueError, match="gas.drag"):
        vw.study(changed, run, out, analyze_only=True)


def test_set_changes_the_studied_case_and_a_bad_key_is_one_line(vw, tmp_path, monkeypatch, capsys):
    studied = []
    monkeypatch.setattr(vw, "study", lambda case, *args, **kwargs: studied.append(case) or {})
    assert vw.main(["--runs", str(tmp_path), "--set", "contact.rolling_friction=0.025", "--analyze-only"]) == 0
    assert studied[0].contact.rolling_friction == 0.025
    assert vw._case_info(studied[0])["changed"] == [["contact.rolling_friction", 0.025]]
    assert vw._case_info(load_case(vw.CASE_FILE))["changed"] == []
    assert vw._case_info(vw.case_with(["gas.wall_friction=true"]))["wall_friction"] is True
    assert vw._walls(vw._case_info(load_case(vw.CASE_FILE))) == "walls the same"
    slippery = vw._case_info(vw.case_with(["walls.front.friction=0", "walls.back.friction=0"]))
    assert vw._walls(slippery) == "walls the same but front and back: e = 0.9, μ = 0"
    assert vw.main(["--runs", str(tmp_path), "--set", "contact.rolling=0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact.rolling" in err[0] and "rolling_friction" in err[0]


def test_a_run_folder_from_before_the_cost_records_reports_no_cost(vw, tmp_path):
    """A run folder begun before legs.jsonl (its log.txt only) is analysed all the same; its cost is 'not
    recorded' rather than a guess parsed from the log."""
    (tmp_path / "log.txt").write_text("2026-12-21 11:10:00 packed bed of 17562 particles ready in 276.4 s\n")
    assert vw.run_cost(tmp_path) is None
    line = vw._cost_line({"cost": None}, {})
    assert line.startswith("Cost: not recorded")


def test_summary_sets_every_report_beside_the_recommended_settings(vw, tmp_path):
    """The one table of all reports: a row per report and per branch it set beside its run, each with what it
    changes against the recommended report's case; a report made before the changes were recorded has them
    from its command's --set values."""
    def report(folder, changed, command, f, branches=()):
        case = {"dt": 1.17e-5} | ({} if changed is None else {"changed": changed})
        row = {"t_start": 5.0, "t_end": 20.0, "pressure_frequency": f, "pressure_std": 60.0, "mean_bed_height": 0.1,
               "bed_height_frequency": 2.9, "pressure_drop_ratio": 0.97}
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        (tmp_path / folder / "results.json").write_text(json.dumps(
            {"command": command, "run_dir": f"/runs/{folder or 'main'}", "case": case, "analysis": row,
             "sensitivity": [row | {"run": f"/runs/{b}", "kind": "branch of /runs/x at t = 12 s", "changes": "a 0 -> 1"}
                             for b in branches]}), encoding="utf-8")

    report("recommended", [["contact.rolling_friction", 0.025]], "run.py", 3.09)
    report("hm", [["contact.rolling_friction", 0.025], ["contact.model", "hertz_mindlin"]], "run.py", 2.91, ["b1"])
    report("", None, "run.py --runs main --analyze-only", 3.32)
    report("old", None, "run.py --set contact.rolling_friction=0.025 --set gas.u0=1.07", 3.04)
    rows = [line for line in vw.summary(tmp_path).splitlines() if line.startswith("| [")]
    assert rows[0].startswith("| [recommended/](recommended/) | `recommended` | — (the recommended settings) | 5–20 | 3.09 |")
    assert "| `main` | contact.rolling_friction = 0 (the case file's) | 5–20 | 3.32 |" in rows[1]
    assert "| [hm/](hm/) | `hm` | contact.model = 'hertz_mindlin' | 5–20 | 2.91 |" in rows[2]
    assert "| [hm/](hm/) | `b1` | branch of x at t = 12 s: a 0 -> 1 |" in rows[3]
    assert "| [old/](old/) | `old` | gas.u0 = 1.07 | 5–20 | 3.04 |" in rows[4] and len(rows) == 5
