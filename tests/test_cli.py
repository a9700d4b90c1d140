"""The command line on bad input: one line on stderr naming the key, the value and the allowed range,
exit code 2, no traceback, and nothing run (no output folder made)."""

import subprocess
import sys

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


def test_cases_lists_the_embedded_cases(capsys):
    rc, out, _ = cli(capsys, "cases")
    assert rc == 0 and "tsuji_small (default):" in out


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
    assert q["dt"]["note"] == "t_c/10"
    for setting, words in (("contact.stifness=3", ("contact.stifness", "did you mean 'contact.stiffness'")),
                           ("time.steps_per_contact=2", ("time.steps_per_contact = 2", ">= 5")),
                           ("stiffness", ("--set stiffness: expected TABLE.KEY=VALUE",))):
        rc, _, err = cli(capsys, "run", path, "--set", setting, "-o", tmp_path / "run")
        assert rc == 2
        assert_one_line(err, *words)
    assert not (tmp_path / "run").exists()
