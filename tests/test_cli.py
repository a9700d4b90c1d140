"""The command line on bad input: one line on stderr naming the key, the value and the allowed range,
exit code 2, no traceback, and nothing run (no output folder made)."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w

from fluidbed.checks import lattice_capacity
from fluidbed.cli import EXIT_BAD_INPUT, main
from small_cases import small_case_dict


def case_dict(**tables):
    """The shared small bed, run for 0.01 s unless the tables say otherwise."""
    data = small_case_dict(**tables)
    data.setdefault("time", {}).setdefault("t_end", 0.01)
    return data


def write(tmp_path, data, name="case.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


def cli(capsys, *args):
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line(err, *words):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("fluidbed: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], lines[0]


BAD = {
    "d <= 0": ({"particles": {"diameter": 0.0}}, ["particles.diameter = 0.0", "allowed: a number > 0"]),
    "d < 0": ({"particles": {"diameter": -4e-3}}, ["particles.diameter = -0.004", "allowed: a number > 0"]),
    "rho <= 0": ({"particles": {"density": 0.0}}, ["particles.density = 0.0", "allowed: a number > 0"]),
    "e > 1": ({"contact": {"restitution": 1.1}}, ["contact.restitution = 1.1", "allowed: a number > 0 and <= 1"]),
    "e = 0": ({"contact": {"restitution": 0.0}}, ["contact.restitution = 0.0", "allowed: a number > 0 and <= 1"]),
    "wall e > 1": ({"walls": {"bottom": {"restitution": 2.0}}}, ["walls.bottom.restitution = 2.0", "<= 1"]),
    "mu_f < 0": ({"contact": {"friction": -0.2}}, ["contact.friction = -0.2", "allowed: a number >= 0"]),
    "K < 1 in the case": ({"similarity": {"K": 0.5}}, ["similarity.K = 0.5", "allowed: a number >= 1"]),
    "U0 < 0": ({"gas": {"u0": -0.5}}, ["gas.u0 = -0.5", "allowed: a number >= 0"]),
    "wrong type": ({"particles": {"density": "glass"}}, ["particles.density = 'glass'", "not a number",
                                                         "allowed: a number > 0"]),
    "boolean for a number": ({"gas": {"u0": True}}, ["gas.u0 = true", "not a number"]),
    "unknown key": ({"gas": {"uo": 2.0}}, ["gas.uo: unknown key; did you mean 'gas.u0'?"]),
    "too many particles": ({"particles": {"count": 10**6}}, ["particles.count = 1000000", "do not fit the domain",
                                                            "allowed: at most"]),
    "dt above t_c/5": ({"time": {"dt": 2e-4}}, ["time.dt = 0.0002 s", "above the stable limit t_c/5",
                                               "allowed: > 0 and <= "]),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_case_files(tmp_path, capsys, name):
    tables, words = BAD[name]
    path = write(tmp_path, case_dict(**tables))
    rc, out, err = cli(capsys, "run", path, "-o", tmp_path / "run", "-q")
    assert rc == EXIT_BAD_INPUT == 2
    assert_one_line(err, *words)
    assert not (tmp_path / "run").exists()  # nothing ran


def test_K_below_one_on_the_command_line(tmp_path, capsys):
    path = write(tmp_path, case_dict())
    for K, shown in ((0.5, "0.5"), (float("nan"), "nan")):
        rc, _, err = cli(capsys, "run", path, "--K", K, "-o", tmp_path / "run")
        assert rc == 2
        assert_one_line(err, f"--K = {shown}: out of range (allowed: a number >= 1 and <= 1000)")
    rc, _, err = cli(capsys, "scale", path, "--K", 0.5)
    assert rc == 2
    assert_one_line(err, "K = 0.5 is out of range (allowed: >= 1 and <= 1000)")


def test_a_K_that_makes_the_particles_too_big_for_the_box(tmp_path, capsys):
    rc, _, err = cli(capsys, "run", write(tmp_path, case_dict()), "--K", 4, "-o", tmp_path / "run")
    assert rc == 2
    assert_one_line(err, "domain.ly: 0.012 m is not larger than the (scaled) particle diameter 0.016 m")


def test_a_bed_height_that_does_not_fit(tmp_path, capsys):
    data = case_dict(particles={"count": None, "bed_height": 0.18})
    del data["particles"]["count"]
    rc, _, err = cli(capsys, "run", write(tmp_path, data), "-o", tmp_path / "run")
    assert rc == 2
    assert_one_line(err, "particles.bed_height = 0.18 m", "allowed: bed_height <= ")


def test_the_largest_count_that_fits_passes_the_checks(tmp_path, capsys):
    per_layer, layers = lattice_capacity((0.05, 0.012, 0.2), 4e-3)
    path = write(tmp_path, case_dict(particles={"count": per_layer * layers + 1}))
    rc, _, err = cli(capsys, "run", path, "-o", tmp_path / "run")
    assert rc == 2 and f"at most {per_layer * layers:,} virtual particles" in err


def test_files_that_cannot_be_read(tmp_path, capsys):
    rc, _, err = cli(capsys, "run", tmp_path / "nowhere.toml")
    assert rc == 2
    assert_one_line(err, "nowhere.toml: cannot read the case file (No such file or directory)")
    broken = tmp_path / "broken.toml"
    broken.write_text('[particles]\ndiameter = 4e-3\ndensity = "2500\n', encoding="utf-8")
    rc, _, err = cli(capsys, "run", broken)
    assert rc == 2
    assert_one_line(err, "broken.toml: not valid TOML (", "line 3")
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'name = "lit de sable \xe0 bulles"\n')
    rc, _, err = cli(capsys, "run", latin)
    assert rc == 2
    assert_one_line(err, "latin.toml: the case file is not UTF-8 text")
    rc, _, err = cli(capsys, "run", "tsuji_smal")
    assert rc == 2
    assert_one_line(err, "no embedded case named 'tsuji_smal'; did you mean 'tsuji_small'?")


def test_bad_run_options(tmp_path, capsys):
    path = write(tmp_path, case_dict())
    rc, _, err = cli(capsys, "run", path, "--t-end", -1, "-o", tmp_path / "run")
    assert rc == 2
    assert_one_line(err, "--t-end = -1.0: out of range (allowed: a number > 0")
    assert not (tmp_path / "run").exists()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "something").write_text("x")
    rc, _, err = cli(capsys, "run", path, "-o", tmp_path / "full")
    assert rc == 2
    assert_one_line(err, "the output folder exists and is not empty (use --resume to continue a run)")


def test_bad_resume(tmp_path, capsys):
    rc, _, err = cli(capsys, "run", "--resume", tmp_path / "nothing")
    assert rc == 2
    assert_one_line(err, "nothing: no such run folder")
    (tmp_path / "empty").mkdir()
    rc, _, err = cli(capsys, "run", "--resume", tmp_path / "empty")
    assert rc == 2
    assert_one_line(err, "empty: no checkpoint.npz to start from")
    rc, _, err = cli(capsys, "run", "tsuji_small", "--resume", tmp_path / "empty")
    assert rc == 2
    assert_one_line(err, "--resume: a case cannot be given with --resume")


def test_several_problems_give_one_line_each(tmp_path, capsys):
    path = write(tmp_path, case_dict(particles={"diameter": -1.0, "density": -1.0}))
    rc, _, err = cli(capsys, "run", path)
    assert rc == 2
    lines = err.strip().splitlines()
    assert [ln.split(" =")[0] for ln in lines] == ["fluidbed: error: particles.diameter",
                                                   "fluidbed: error: particles.density"]


@pytest.mark.parametrize("tables, words", [
    ({"partcles": {"count": 5}}, "partcles: unknown key; did you mean 'particles'?"),
    ({"time": {"dt": 1e-3}}, "time.dt = 0.001 s: above the stable limit"),
])
def test_end_to_end_in_a_subprocess(tmp_path, tables, words):
    """The installed entry point: exit code 2, one line on stderr, no traceback, nothing on stdout."""
    path = write(tmp_path, case_dict(**tables))
    proc = subprocess.run([sys.executable, "-m", "fluidbed.cli", "run", str(path), "-o", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    assert_one_line(proc.stderr, words)
    assert not (tmp_path / "run").exists()


def test_cases_lists_the_embedded_cases_and_the_laws(capsys):
    from fluidbed.dem.contact import CONTACT_LAWS
    from fluidbed.gas.drag import DRAG_LAW_REGISTRY

    rc, out, _ = cli(capsys, "cases")
    assert rc == 0 and "tsuji_small (default):" in out
    assert "  gidaspow (default): " in out and "  linear (default): " in out
    for law in (*DRAG_LAW_REGISTRY, *CONTACT_LAWS.values()):
        assert f"  {law.name}" in out and law.reference in out


def test_set_overrides_a_case_value_and_is_validated(tmp_path, capsys):
    """--set changes one value (TOML syntax) and goes through the same validation as the file."""
    import json

    path = write(tmp_path, case_dict())
    rc, out, _ = cli(capsys, "scale", path, "--K", 2, "--json")
    base = json.loads(out)["quantities"]
    rc, out, _ = cli(capsys, "scale", path, "--K", 2, "--json", "--set", "contact.stiffness=3200",
                     "--set", "time.steps_per_contact=10")
    assert rc == 0
    q = json.loads(out)["quantities"]
    # t_c ~ k^-1/2: four times the spring halves the contact; ten steps per contact instead of twenty
    assert q["contact_duration"]["virtual"] == pytest.approx(0.5 * base["contact_duration"]["virtual"], rel=1e-3)
    assert q["dt"]["virtual"] == pytest.approx(q["contact_duration"]["virtual"] / 10, rel=1e-3)
    assert q["dt"]["note"] == "t_c/10 (time.steps_per_contact)"
    # a low restitution needs more steps than asked for (30 alpha(e)), and the note says why
    from fluidbed.dem.contact import steps_per_contact
    rc, out, _ = cli(capsys, "scale", path, "--K", 2, "--json", "--set", "contact.restitution=0.1",
                     "--set", "time.steps_per_contact=10")
    q = json.loads(out)["quantities"]
    steps = steps_per_contact(0.1, 10)
    assert steps > 10 and q["dt"]["virtual"] == pytest.approx(q["contact_duration"]["virtual"] / steps, rel=1e-3)
    assert q["dt"]["note"].startswith(f"t_c/{steps:.3g}: more than time.steps_per_contact = 10")
    for setting, words in (("contact.stifness=3", ("contact.stifness", "did you mean 'contact.stiffness'")),
                           ("time.steps_per_contact=2", ("time.steps_per_contact = 2", ">= 5")),
                           ("stiffness", ("--set stiffness: expected TABLE.KEY=VALUE",))):
        rc, _, err = cli(capsys, "run", path, "--set", setting, "-o", tmp_path / "run")
        assert rc == 2
        assert_one_line(err, *words)
    assert not (tmp_path / "run").exists()


# --- a new user's first hour (issue 17) ------------------------------------------------------------------------


def test_version_and_did_you_mean(capsys):
    from fluidbed import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"fluidbed {__version__}"
    with pytest.raises(SystemExit) as exc:
        main(["run", "--t_end", "1", "--no-figure"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "fluidbed run: error: unrecognized arguments: --t_end" in err
    assert "--t_end: did you mean --t-end?" in err and "Traceback" not in err
    with pytest.raises(SystemExit):
        main(["analyze", "RUN", "--hieght", "0.2"])
    assert "--hieght: did you mean --height?" in capsys.readouterr().err


def test_bench_dem_help_names_no_path_outside_the_clone():
    proc = subprocess.run([sys.executable, "-m", "fluidbed.cli", "bench", "dem", "--help"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and "d = 4.64 mm" in proc.stdout and "shared/" not in proc.stdout


def test_an_embedded_name_is_never_hidden_by_a_folder(tmp_path, capsys, monkeypatch):
    """make run leaves runs/tsuji_small/; an older fluidbed left tsuji_small/ itself: neither hides the case."""
    from fluidbed.case import load_embedded
    from fluidbed.runner import default_outdir

    monkeypatch.chdir(tmp_path)
    assert default_outdir(load_embedded("tsuji_small")) == Path("runs") / "tsuji_small"
    (tmp_path / "runs" / "tsuji_small").mkdir(parents=True)
    assert default_outdir(load_embedded("tsuji_small")) == Path("runs") / "tsuji_small-2"
    (tmp_path / "tsuji_small").mkdir()
    (tmp_path / "tsuji_small" / "case.resolved.toml").write_text("")
    rc, out, _ = cli(capsys, "scale", "tsuji_small", "--K", 1)
    assert rc == 0 and "case tsuji_small: K = 1" in out
    rc, _, err = cli(capsys, "run", "tsuji_small", "--K", 0.5)  # the embedded case, checked as such
    assert rc == 2 and "--K = 0.5: out of range" in err
    rc, _, err = cli(capsys, "scale", "runs", "--K", 1)  # a folder that is no case: said so
    assert rc == 2
    assert_one_line(err, "runs: a folder, not a case file (give a .toml case file or an embedded case name)")
    rc, _, err = cli(capsys, "scale", "tsuji_small/", "--K", 1)
    assert_one_line(err, "a run folder's case is tsuji_small/case.resolved.toml")
    (tmp_path / "mine").write_text(tomli_w.dumps(dict(case_dict(), name="mine")), encoding="utf-8")
    rc, out, _ = cli(capsys, "scale", "mine", "--K", 1)  # a case file wins, with or without .toml
    assert rc == 0 and "case mine: K = 1" in out


def test_u0_relative_to_umf_on_the_command_line(tmp_path, capsys):
    from fluidbed.correlations import umf_wen_yu

    path = write(tmp_path, case_dict())
    u_mf = float(umf_wen_yu(4e-3, 2500.0, 1.205, 1.8e-5))
    rc, out, _ = cli(capsys, "scale", path, "--K", 1, "--json", "--set", "gas.u0_over_umf=1.5")
    q = json.loads(out)["quantities"]
    assert rc == 0 and q["re_u0"]["real"] == pytest.approx(1.205 * 1.5 * u_mf * 4e-3 / 1.8e-5, rel=1e-9)
    rc, out, _ = cli(capsys, "scale", path, "--K", 1, "--set", "gas.u0_over_umf=0.8")
    assert rc == 0 and "warning: U0 / U_mf = 0.8 < 1" in out
    rc, out, _ = cli(capsys, "scale", path, "--K", 1)
    assert rc == 0 and "U0 / U_mf" not in out  # u0 = 2 m/s = 1.18 U_mf
    rc, _, err = cli(capsys, "run", path, "--set", "gas.u0_over_umf=0", "-o", tmp_path / "run")
    assert rc == 2
    assert_one_line(err, "gas.u0_over_umf = 0: out of range (allowed: a number > 0 and <= 100)")


def test_the_end_a_run_was_given_is_where_resume_goes(tmp_path, capsys):
    """run --t-end 0.02 records 0.02 s; --resume goes there and says when the run is finished; --t-end runs
    it further; an end before the checkpoint is refused."""
    path = write(tmp_path, case_dict(time={"t_end": 1.0, "settle_time": 0.05}))
    run = tmp_path / "run"
    rc, out, err = cli(capsys, "run", path, "--t-end", 0.02, "-o", run, "-q", "--no-figures")
    assert rc == 0 and "t_end = 0.02" in (run / "case.resolved.toml").read_text()
    t_first = json.loads((run / "summary.json").read_text())["time"]
    assert 0.02 <= t_first < 0.03
    rc, out, _ = cli(capsys, "run", "--resume", run, "-q")
    assert rc == 0 and f"{run}: the run is finished at t = {t_first:.6g} s (its t_end is 0.02 s)" in out
    assert json.loads((run / "summary.json").read_text())["time"] == t_first  # nothing ran
    rc, _, err = cli(capsys, "run", "--resume", run, "--t-end", 0.01)
    assert rc == 2
    assert_one_line(err, "--t-end = 0.01 s: the run in", "is at t = ", "(allowed: a later time)")
    rc, out, _ = cli(capsys, "run", "--resume", run, "--t-end", 0.03, "-q", "--no-figures")
    assert rc == 0 and "t_end = 0.03" in (run / "case.resolved.toml").read_text()
    assert 0.03 <= json.loads((run / "summary.json").read_text())["time"] < 0.04
    rc, out, _ = cli(capsys, "run", "--resume", run, "-q")
    assert rc == 0 and "the run is finished" in out and "(its t_end is 0.03 s)" in out


def test_a_run_of_a_bed_the_gas_cannot_fluidize_is_warned_about(tmp_path, capsys):
    path = write(tmp_path, case_dict(gas={"u0": 1.0}))  # U_mf = 1.70 m/s
    rc, out, err = cli(capsys, "run", path, "-o", tmp_path / "run", "-q", "--no-figures")
    assert rc == 0
    assert err.startswith("fluidbed: warning: U0 / U_mf = 0.588 < 1 (gas.u0 = 1 m/s, U_mf (Wen-Yu) = 1.701 m/s)")
    assert "warning: U0 / U_mf = 0.588" in (tmp_path / "run" / "log.txt").read_text()
    # 0.01 s of a packed bed: all start-up, no means, and said so
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["startup_end_s"] is None and summary["pressure_drop_Pa"] is None
    assert summary["pressure_drop_last_Pa"] > 0
    assert "startup_end_s                  - (the whole record is start-up" in out


@pytest.fixture
def synthetic_run(tmp_path):
    """A synthetic run folder of the paper's size: 1.2 m high, 0.6 m wide, 30 x 60 cells, 2 s."""
    import numpy as np

    from fluidbed.analysis.synthetic import disc_field, grid_centres, write_frames_h5

    x_c, z_c, _, _ = grid_centres(0.6, 1.2, 30, 60)
    t = np.arange(0.0, 2.0, 0.02)
    eps = np.stack([disc_field(x_c, z_c, [(0.3, 0.3 + tn % 0.5, 0.12)], bed_height=0.9) for tn in t])
    write_frames_h5(tmp_path / "run", x_c, z_c, gas_time=t, eps=eps, bed_time=t,
                    pressure_drop=np.full(t.size, 1.0e4), bed_height=np.full(t.size, 0.9))
    return tmp_path / "run"


@pytest.mark.parametrize("option, value, words", [
    ("--threshold", "nan", "--threshold = nan: out of range (allowed: a void fraction > 0 and < 1)"),
    ("--threshold", "5", "--threshold = 5.0: out of range (allowed: a void fraction > 0 and < 1)"),
    ("--height", "-1", "--height = -1.0: out of range (allowed: a height > 0 and < 1.2, the domain's height, in m)"),
    ("--height", "1.5", "--height = 1.5: out of range (allowed: a height > 0 and < 1.2, the domain's height, in m)"),
    ("--min-diameter", "-1", "--min-diameter = -1.0: out of range (allowed: a diameter >= 0 and <= 0.6, the bed "
                             "width, in m)"),
    ("--t-start", "nan", "--t-start = nan: out of range (allowed: a time >= 0, in s)"),
    ("--t-start", "2.5", "--t-start = 2.5 s: the run's frames end at t = 1.98 s (allowed: a time >= 0 and < 1.98 s)"),
    ("--velocity-window", "0", "--velocity-window = 0: out of range (allowed: a whole number of gas frames >= 1)"),
])
def test_analyze_options_are_checked_like_case_keys(synthetic_run, capsys, option, value, words):
    rc, out, err = cli(capsys, "analyze", synthetic_run, option, value)
    assert rc == 2 and out == ""
    assert_one_line(err, words)
    assert not (synthetic_run / "analysis").exists()  # nothing written


def test_analyze_rise_velocity_by_the_papers_single_step_method(synthetic_run, capsys):
    """--velocity-window 1: the centroid's displacement over the crossing's frame step; the disc rises at 1 m/s."""
    for window in ("1", "3"):
        rc, out, _ = cli(capsys, "analyze", synthetic_run, "--velocity-window", window, "--json")
        summary = json.loads(out)
        assert rc == 0 and summary["inputs"]["velocity_window"] == int(window)
        assert summary["bubbles"]["count"] > 0
        assert summary["bubbles"]["mean_rise_velocity"] == pytest.approx(1.0, rel=0.02)


def test_analyze_defaults_follow_the_run_and_say_so(synthetic_run, capsys):
    """No case in the frames: the height is 0.8 of the first recorded bed height, the filter three cells
    (0.06 m) or 0.13 of the width (0.078 m); a height above the bed surface is warned about."""
    rc, out, _ = cli(capsys, "analyze", synthetic_run, "--json")
    summary = json.loads(out)
    assert rc == 0 and summary["inputs"]["height"] == pytest.approx(0.72)
    assert summary["inputs"]["min_diameter"] == pytest.approx(0.078)
    assert summary["bubbles"]["count"] > 0 and summary["warnings"] == []
    rc, out, _ = cli(capsys, "analyze", synthetic_run)
    assert "height 0.72 m by default: 0.8 of the first recorded bed height 0.9 m" in out
    assert "min diameter 0.078 m by default: 0.13 of the bed width 0.6 m" in out
    assert "exp." not in out and "paper" not in out
    rc, out, err = cli(capsys, "analyze", synthetic_run, "--height", "1.0", "--json")
    assert rc == 0 and err.startswith("fluidbed: warning: the measuring height 1 m is above the bed surface")
    rc, out, _ = cli(capsys, "analyze", synthetic_run, "--height", "1.0", "--min-diameter", "0.5")
    assert "warning: the measuring height 1 m is above the bed surface (mean bed height 0.9 m)" in out
    assert "no bubble crossed z = 1 m" in out
    assert "(no consistency ratio: no bubble passed the size filter)" in out


def test_the_packed_bed_progress_says_what_each_stage_is(tmp_path):
    """A bed filled to a height settles twice: once poured, once trimmed to the height; each stage is named."""
    import io

    from fluidbed.case import case_from_dict
    from fluidbed.runner import run_case

    data = case_dict(time={"t_end": 0.005, "settle_time": 0.05})
    data["particles"] = {"diameter": 4e-3, "density": 2500.0, "bed_height": 0.05}
    stream = io.StringIO()
    run_case(case_from_dict(data), tmp_path / "run", progress=True, use_cache=False, figures=False, stream=stream)
    lines = [ln for ln in stream.getvalue().splitlines() if "packed bed" in ln]
    assert lines[0].startswith("[fluidbed] making the packed bed (kept for later runs): stage 1 of 2, ")
    assert "particles from a loose lattice settle for 0.05 s (time.settle_time): step " in lines[0]
    last = lines[-1]
    assert re.fullmatch(r"\[fluidbed\] making the packed bed \(kept for later runs\): stage 2 of 2, the ([\d,]+) "
                        r"below the bed height 0\.05 m settle again for 0\.0125 s: step ([\d,]+) / \2", last), last
    n = int(re.search(r"the ([\d,]+) below", last)[1].replace(",", ""))
    assert n == json.loads((tmp_path / "run" / "summary.json").read_text())["particles"]


# --- memory, the gas step, bench options and signals -------------------------------------------------


@pytest.fixture
def sixteen_gigabytes(monkeypatch):
    """A machine of 16 GB, whatever this one has."""
    import fluidbed.checks

    monkeypatch.setattr(fluidbed.checks, "machine_memory", lambda: 16 * 10**9)


def test_a_bed_too_big_for_the_memory_is_refused_naming_the_count_the_estimate_and_a_K_that_fits(
        tmp_path, capsys, sixteen_gigabytes):
    """The paper's bed at K = 1: about 2 x 10^9 particles, 2 TB at 1 kB each: refused before any filling,
    with the smallest K (two digits) at which it fits, and that K does fit while one tenth less does not."""
    from fluidbed.bed import fill_count
    from fluidbed.case import load_embedded
    from fluidbed.checks import BASE_MEMORY, BYTES_PER_PARTICLE, preflight
    from fluidbed.similarity import scale

    n = fill_count(scale(load_embedded("paper_pseudo2d"), K=1.0))
    assert 1.9e9 < n < 2.1e9  # 1.15 x 0.6 x 1 m x 0.037 m x 1 m / (pi/6 (0.29 mm)^3)
    rc, out, err = cli(capsys, "run", "paper_pseudo2d", "--K", 1, "-o", tmp_path / "run")
    assert rc == 2
    m = re.search(r"K >= ([0-9.]+) would fit\)$", err.strip())
    assert_one_line(err, f"particles.bed_height = 1.0 m: {n:,} virtual particles at K = 1 need about 2 TB of memory "
                         f"(1000 B a particle), more than the 16 GB of this machine (allowed: at most "
                         f"{int((16e9 - BASE_MEMORY) / BYTES_PER_PARTICLE):,} particles here; K >= ")
    assert not (tmp_path / "run").exists()
    k_fit = float(m.group(1))
    assert k_fit == pytest.approx(((n * BYTES_PER_PARTICLE) / (16e9 - BASE_MEMORY)) ** (1 / 3), abs=0.1)
    preflight(load_embedded("paper_pseudo2d"), K=k_fit)  # fits
    with pytest.raises(ValueError, match="need about"):
        preflight(load_embedded("paper_pseudo2d"), K=k_fit - 0.1)


def test_a_kilometre_box_of_10_to_the_15_particles_is_refused(tmp_path, capsys, sixteen_gigabytes):
    path = write(tmp_path, {"name": "huge", "domain": {"lx": 1000.0, "ly": 1000.0, "lz": 1000.0},
                            "particles": {"diameter": 4e-3, "density": 2500.0, "count": 10**15}})
    rc, _, err = cli(capsys, "run", path, "-o", tmp_path / "run")
    assert rc == 2
    # one line per problem: the memory, and the spring that 1 km of particles would crush
    memory, spring = err.splitlines()
    assert_one_line(memory + "\n", "particles.count = 1000000000000000: 1,000,000,000,000,000 virtual particles at "
                    "K = 1 need about 1 EB of memory", "K >= 410 would fit")  # (10^15 / 1.55 x 10^7)^(1/3) = 401
    assert spring.startswith("fluidbed: error: contact.stiffness = 800 N/m: too soft")
    assert not (tmp_path / "run").exists()


def test_the_machine_memory_is_the_physical_memory_or_less():
    from fluidbed.checks import machine_memory

    total = int(re.search(r"^MemTotal:\s+(\d+) kB", open("/proc/meminfo").read(), re.M).group(1)) * 1024
    assert 0 < machine_memory() <= total


def test_a_fixed_gas_step_above_the_gas_stability_limit_is_refused(tmp_path, capsys):
    """The limit of the gas alone on the 4 x 16 grid, dt_gas = 1 / (u0/dz + 2 nu (1/dx^2 + 1/dz^2)) (CFL
    number 1, the viscous limit): the most DEM steps per gas step are floor(dt_gas / dt); one more is refused
    before anything runs, and 10^6 (a 36 s gas step) too."""
    from fluidbed.case import case_from_dict
    from fluidbed.checks import preflight
    from fluidbed.similarity import scale

    data = case_dict()
    dt = scale(case_from_dict(data)).dt
    dx, dz, nu = 0.05 / 4, 0.2 / 16, 1.8e-5 / 1.205
    n_max = math.floor(1.0 / (2.0 / dz + 2.0 * nu * (1 / dx**2 + 1 / dz**2)) / dt)
    assert 100 < n_max < 300
    preflight(case_from_dict(case_dict(gas={"coupling_interval": n_max})))
    for n in (n_max + 1, 10**6):
        path = write(tmp_path, case_dict(gas={"coupling_interval": n}))
        rc, _, err = cli(capsys, "run", path, "-o", tmp_path / "run")
        assert rc == 2
        assert_one_line(err, f"gas.coupling_interval = {n}: a gas step of {n} DEM steps", "above the gas stability "
                             "limit", f"(allowed: 0, the gas step chosen from the CFL number, or 1 to {n_max})")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("option, value", [("--n", 0), ("--n", -5), ("--n", 588_351), ("--steps", -1),
                                           ("--steps", 0)])
def test_bad_bench_options(tmp_path, capsys, monkeypatch, option, value):
    """Refused before anything is settled or timed (nothing is written to the bed cache)."""
    from fluidbed.bench import BENCH_BOX, BENCH_D
    from fluidbed.checks import lattice_capacity

    monkeypatch.setenv("FLUIDBED_CACHE", str(tmp_path / "cache"))
    per_layer, layers = lattice_capacity(BENCH_BOX, BENCH_D)
    assert per_layer * layers == 588_350
    args = {"--n": 1000, "--steps": 10, option: value}
    rc, out, err = cli(capsys, "bench", "dem", *[str(a) for kv in args.items() for a in kv])
    assert rc == 2 and out == ""
    allowed = "an integer >= 1 and <= 588,350, the particles the slab box holds" if option == "--n" else \
        "an integer >= 1 and <= 10,000,000"
    assert_one_line(err, f"{option} = {value}: out of range (allowed: {allowed})")
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("command, target", [
    (["analyze", "RUN"], "fluidbed.cli.cmd_analyze"),
    (["bench", "dem", "--n", "10", "--steps", "1"], "fluidbed.bench.bench_dem"),
    (["validate", "similarity", "-o", "OUT", "-q"], "fluidbed.studies.similarity.validate_similarity"),
    (["sweep", "SWEEP"], "fluidbed.sweep.run_sweep"),
])
def test_every_command_stopped_by_a_signal_exits_128_plus_it_with_one_line(tmp_path, capsys, monkeypatch, command,
                                                                           target):
    """SIGTERM while a command works (here: at the start of its work) ends it with exit 143 and one line."""
    import importlib
    import os
    import signal
    import time

    module, name = target.rsplit(".", 1)

    def terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # the signal interrupts this
        raise AssertionError("SIGTERM did not stop the command")

    monkeypatch.setattr(importlib.import_module(module), name, terminated)
    if "SWEEP" in command:
        monkeypatch.setattr("fluidbed.sweep.load_sweep", lambda path, output=None: object())  # any sweep file
    argv = [str(tmp_path / "run") if a == "RUN" else str(tmp_path / "out") if a == "OUT" else
            str(tmp_path / "sweep.toml") if a == "SWEEP" else a for a in command]
    rc, out, err = cli(capsys, *argv)
    assert rc == 143, err
    assert err.count("\n") == 1 and "Traceback" not in err and "fluidbed: " in err, err
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are given back
