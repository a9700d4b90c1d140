"""``fluidbed validate similarity``: its pure functions, and (on a tiny bed) its fluidized runs, which live in
checkpointed run folders so that a longer window continues a stored run and a stopped one is not lost."""

import math

import numba
import numpy as np
import pytest

from fluidbed.cli import main
from fluidbed.analysis.fits import fit_power_law
from fluidbed.studies.paper import PAPER_COUNT, paper_table
from fluidbed.studies.similarity import (
    REAL_BED,
    ValidationStopped,
    default_window,
    distributor_pressure_extrapolations,
    fluidized_run,
    ratio_checks,
    similarity_case,
)
from fluidbed.similarity import scale


def test_distributor_pressure_extrapolations():
    """p at the cell centres z = (k + 1/2) dz; the distributor is z = 0. Uniform gradient: both exact;
    a gradient steepening towards the distributor (p = P - g z + c z^2): the quadratic exact, the
    linear short by 0.75 c dz^2."""
    z = (np.arange(6) + 0.5) * 0.008
    P, g, c, head, weight = 400.0, 5000.0, 2.0e5, 2.0, 350.0
    uniform = np.broadcast_to(P - g * z, (3, 4, 6))
    out = distributor_pressure_extrapolations(uniform, head, weight)
    assert out["linear"] == pytest.approx((P - head) / weight) and out["quadratic"] == pytest.approx((P - head) / weight)
    steep = np.broadcast_to(P - g * z + c * z * z, (3, 4, 6))
    out = distributor_pressure_extrapolations(steep, head, weight)
    assert out["quadratic"] == pytest.approx((P - head) / weight, rel=1e-12)
    assert out["linear"] == pytest.approx((P - 0.75 * c * 0.008**2 - head) / weight, rel=1e-12)
    # frames of a 3-D gas, (frames, nx, ny, nz): the same rows averaged over x and y
    assert distributor_pressure_extrapolations(np.broadcast_to(P - g * z + c * z * z, (3, 4, 5, 6)), head,
                                               weight) == pytest.approx(out, rel=1e-12)


def test_paper_table_counts_and_ideal_loads():
    rows = paper_table(1.0e6, (1e-3, 1e-7))
    assert [r["count"] for r in rows] == [PAPER_COUNT, 19_200_000, 2_400_000, 300_000, 37_500]
    for r in rows:
        # constant cost per particle-step: the load falls exactly like K^-4.5 (N ~ K^-3, dt ~ K^1.5)
        assert r["load_constant_ratio"] == pytest.approx(r["K"] ** -4.5, rel=1e-9)
        assert r["load_overhead_ratio"] >= r["load_constant_ratio"] * (1 - 1e-12)
    assert rows[0]["paper_ratio"] == 1.0 and rows[1]["paper_ratio"] == pytest.approx(1 / 388)
    assert rows[2]["paper_ratio"] is None


def test_ratio_checks_pass_and_fail():
    res = {
        (1.0, "both"): {"dp": 100.0, "dp_stderr": 1.0, "umf": 0.5},
        (2.0, "fluid"): {"dp": 102.0, "dp_stderr": 1.0, "umf": 0.54},
        (4.0, "drag"): {"dp": 96.0, "dp_stderr": 1.0, "umf": 0.56},
    }
    out = {(c["K"], c["method"]): c for c in ratio_checks(res)}
    assert out[(2.0, "fluid")]["dp_pass"] and out[(2.0, "fluid")]["umf_pass"]
    assert not out[(4.0, "drag")]["dp_pass"] and not out[(4.0, "drag")]["umf_pass"]
    assert out[(2.0, "fluid")]["dp_ratio_stderr"] == pytest.approx(1.02 * math.hypot(1 / 102, 1 / 100))
    # 2 % off with an SE of 1.4 %: a pass, but not at 2 SE (0.02 + 0.029 > 0.03)
    assert not out[(2.0, "fluid")]["dp_decided"]
    far = ratio_checks({(1.0, "both"): res[(1.0, "both")], (4.0, "fluid"): {"dp": 90.0, "dp_stderr": 0.2, "umf": 0.5}})
    assert not far[0]["dp_pass"] and far[0]["dp_decided"]  # 10 % off, SE 0.9 %: a fail at 2 SE
    assert "umf_run_box_ratio" not in out[(2.0, "fluid")]
    with pytest.raises(ValueError):
        ratio_checks({(2.0, "fluid"): res[(2.0, "fluid")]})


def test_validation_case_scales_to_exact_counts():
    for K, n in ((1, 10_240), (2, 1_280), (4, 160)):
        sc = scale(similarity_case(K, "fluid"))
        assert sc.count == n
        assert sc.diameter == pytest.approx(K * REAL_BED["diameter"])
    assert default_window(1) == pytest.approx(1.5)
    assert default_window(2) == pytest.approx(3.0)
    assert default_window(4) == pytest.approx(6.0)


def test_the_cases_are_the_study_s_case_files():
    """slab.toml is the real bed at K = 1 and U0 = 0; umf_box.toml differs from it in the box and the count only."""
    from importlib import resources

    from fluidbed.case import load_case
    from fluidbed.studies.similarity import UMF_BED

    folder = resources.files("fluidbed.studies.similarity")
    assert load_case(folder / "slab.toml") == similarity_case(1.0, "fluid", 0.0)
    assert UMF_BED == {"lx": 0.064, "ly": 0.064, "count": 108_928}
    box = load_case(folder / "umf_box.toml")
    assert box.model_copy(update={"description": similarity_case().description}) == similarity_case(bed=UMF_BED)
    assert similarity_case(2.0, "drag", 1.2).similarity.method == "drag" and similarity_case(u0=1.2).gas.u0 == 1.2
    with pytest.raises(ValueError, match="unknown bed key"):
        similarity_case(bed={"width": 0.1})


def _fake_run(K, label, dp, umf, wall, umf_box=None):
    t = list(np.arange(1, 301) * 0.01)
    box = {} if umf_box is None else {"umf_box": {
        "count": int(108928 / K**3), "diameter": 1e-3 * K, "depth_over_d": 64 / K, "static_height_over_d": 24 / K,
        "static_solids_fraction": 0.57, "weight_Pa": 355.0, "umf_wen_yu": 0.553,
        "packed": {"speeds": [0.11, 0.22, 0.33], "drops": [29.0, 66.0, 110.0], "a": 226.0, "b": 316.0,
                   "umf": umf_box}}}
    return box | {
        "K": K, "method": "fluid" if label == "both" else label, "label": label, "count": int(10240 / K**3),
        "diameter": 1e-3 * K, "dt": 4.6e-6 * K**1.5, "gas_density": 1.205 * K, "cell_over_d": 8 / K, "depth_over_d": 12 / K,
        "static_height_over_d": 24 / K, "weight_Pa": 356.0, "umf_wen_yu": 0.553,
        "packed": {"speeds": [0.11, 0.22, 0.33], "drops": [27.0, 62.0, 104.0], "a": 215.0, "b": 300.0, "umf": umf},
        "fluidized": {"u0": 1.575, "startup": 0.15, "window": 2.85, "t_end": 3.0, "dp": dp, "dp_stderr": 5.0,
                      "stderr_by_block_length": {"0.1": 4.0, "0.2": 5.0}, "block_length": 0.2,
                      "distributor_load_over_weight": 0.05, "inverse_eps_bottom": 1.6,
                      "gas_inertia_over_weight": 0.004 * K,
                      "dp_over_weight": dp / 356.0, "expansion": 2.0, "substeps_mean": 20.0,
                      "wall_per_simulated_s": wall, "particle_steps_per_s": 5e6, "seconds_per_step": wall * 4.6e-6,
                      "loadavg_before": [1.0, 1.0, 1.0], "loadavg_after": [2.0, 2.0, 2.0],
                      "series": {"t": t, "dp": [dp] * len(t), "height": [0.05] * len(t)}},
    }


def _add_run_details(results: dict, u0: float) -> None:
    """What :func:`validate_similarity` adds to :func:`summarise`'s results before the report (made-up values)."""
    results.update(settings=dict(results["settings"], fluidized_u0=u0, numba_threads=1), date="today",
                   total_wall_s=60.0, uptime_start="up", uptime_end="up", command="fluidbed validate similarity",
                   machine={"cpu": "cpu", "cores": 2, "numba_threads": 1, "python": "3", "numba": "0",
                            "numpy": "2", "fluidbed": "0.1"})


def test_report_writes_every_file(tmp_path):
    """The report path the CLI uses, on synthetic runs (no simulation): files, tables and verdicts."""
    from fluidbed.studies.similarity import summarise, write_report

    runs = {(1.0, "both"): _fake_run(1.0, "both", 330.0, 0.79, 400.0),
            (2.0, "fluid"): _fake_run(2.0, "fluid", 335.0, 0.84, 18.0),
            (4.0, "fluid"): _fake_run(4.0, "fluid", 300.0, 0.92, 4.0)}
    results = summarise(runs, ("fluid",), 0.553, dict(REAL_BED), 0.15)
    _add_run_details(results, u0=1.575)
    (tmp_path / "discussion.md").write_text("hand-written words")
    stats = {"dp": 340.0, "dp_stderr": 3.4, "dp_over_weight": 340.0 / 356.0, "distributor_load_over_weight": 0.03,
             "gas_inertia_over_weight": 0.005, "dp_frames_over_weight": {"linear": 0.955, "quadratic": 0.954}}
    results["sensitivity"] = [{"run": f"runs/K{K:g}_x-nz50", "source": f"K{K:g}_x", "K": K, "label": "x",
                               "changes": "gas.nz 25 -> 50", "t_branch": 50.0, "t_start": 50.25, "t_end": 60.0,
                               "stats": dict(stats, dp=dp), "source_same_interval": None}
                              for K, dp in ((1.0, 340.0), (2.0, 343.4))]
    write_report(results, tmp_path, benchmark_path=tmp_path / "bench.md")
    for name in ("README.md", "results.json", "similarity.png", "timing.md", "bench.md"):
        assert (tmp_path / name).stat().st_size > 0
    readme = (tmp_path / "README.md").read_text()
    assert "| `K2_x-nz50` | K2_x | gas.nz 25 -> 50 | 50.25–60.00 |" in readme and "| 1.0100 | — |" in readme
    assert "hand-written words" in readme and "**fail**" in readme and "| pass |" in readme
    assert "| K1_both | 2.85 | 0.0112 | **0.0140** |" in readme  # SE / weight by block length, the one used bold
    # the weight's balance: dP 330/356 + load 0.05 + gas inertia 0.004 K
    assert f"| 1 | both | 1.205 | 0.9270 | 0.0500 | 1.600 | 0.0040 | {330 / 356 + 0.054:.4f} |" in readme
    checks = {c["K"]: c for c in results["checks"]}
    assert checks[2.0]["dp_pass"] and not checks[4.0]["dp_pass"] and not checks[4.0]["umf_pass"]
    assert results["timing"]["fluid"]["exponent"] == pytest.approx(-fit_power_law([1, 2, 4], [400, 18, 4])[0])


def test_the_umf_criterion_uses_the_larger_box_and_reports_the_slab_beside_it(tmp_path):
    """With a U_mf box, the verdict on U_mf comes from it; the fluidized runs' slab is reported, without a verdict."""
    from fluidbed.studies.similarity import UMF_BED, summarise, write_report

    runs = {(1.0, "both"): _fake_run(1.0, "both", 330.0, 0.79, 400.0, umf_box=0.76),
            (4.0, "fluid"): _fake_run(4.0, "fluid", 331.0, 0.92, 4.0, umf_box=0.83)}
    results = summarise(runs, ("fluid",), 0.553, dict(REAL_BED), 0.15, dict(REAL_BED, **UMF_BED))
    (check,) = results["checks"]
    assert check["umf_ratio"] == pytest.approx(0.83 / 0.76) and check["umf_pass"]  # +9.2 %: the box passes
    assert check["umf_run_box_ratio"] == pytest.approx(0.92 / 0.79)  # +16.5 %: the slab alone would fail
    assert results["all_pass"]
    _add_run_details(results, u0=1.575)
    write_report(results, tmp_path)
    readme = (tmp_path / "README.md").read_text()
    assert "### U_mf in the larger box" in readme and "| 4 | fluid | 1,702 | 16 | 16 |" in readme
    assert "16 × 16 diameters across at the largest K" in readme


# --- the fluidized runs' run folders (a tiny bed: 640 spheres of 1 mm at K = 1) ----------------------

TINY_BED = {"count": 640, "lz": 0.1, "nz": 12, "settle_time": 0.05}


@pytest.fixture
def one_thread_and_a_bed_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLUIDBED_CACHE", str(tmp_path / "cache"))
    n = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(n)


def test_a_longer_window_continues_the_stored_run_bit_for_bit(tmp_path, one_thread_and_a_bed_cache, capsys):
    log = []
    kw = {"K": 1.0, "method": "fluid", "u_f": 1.2, "startup": 0.004, "bed_spec": TINY_BED, "log": log.append}
    run_a = tmp_path / "out" / "runs" / "K1_both"
    short = fluidized_run(window=0.03, run_dir=run_a, **kw)
    assert short["t_end"] >= 0.034 and short["run_legs"] == 1
    longer = fluidized_run(window=0.11, run_dir=run_a, **kw)  # continues run a from its checkpoint
    assert "steps/s" not in capsys.readouterr().err
    straight = fluidized_run(window=0.11, run_dir=tmp_path / "b", progress=True, **kw)
    assert "similarity_K1_fluid: t = 0.1140 / 0.1140 s" in capsys.readouterr().err  # the run's progress line
    assert "resumed at t = 0.034" in (run_a / "log.txt").read_text()
    assert math.isfinite(straight["dp_stderr"]) and straight["n_blocks"] >= 10
    assert longer["run_legs"] == 2 and straight["run_legs"] == 1
    for key in ("t_end", "dp", "dp_stderr", "bed_height_mean", "dem_steps", "gas_steps"):
        assert longer[key] == straight[key], key
    assert longer["series"] == straight["series"]
    # the mean over the window is the mean of the bed series the run wrote (dP minus the gas head)
    t, dp = np.array(straight["series"]["t"]), np.array(straight["series"]["dp"])
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(straight["t_end"], abs=2e-3)
    assert min(dp) <= straight["dp"] <= max(dp)

    # a sensitivity branch of run a (here without changes) is reported beside run a over the same interval
    from fluidbed.case import CaseError, case_from_dict
    from fluidbed.runner import branch_run, run_folder_case
    from fluidbed.studies.similarity import bed_info, branch_stats

    branch = tmp_path / "branch"
    branch_run(run_a, case_from_dict(run_folder_case(run_a)), branch, t_end=0.164, progress=False, figures=False)
    source = fluidized_run(window=0.16, run_dir=run_a, **kw)  # run a now covers the branch's interval too
    runs = {(1.0, "both"): dict(bed_info(1.0, "fluid", TINY_BED, log.append)[1], fluidized=source)}
    row = branch_stats(branch, runs, tmp_path / "out", log.append, settle=0.01)
    assert row["source"] == "K1_both" and row["t_branch"] == pytest.approx(0.114, abs=1e-3)
    assert row["stats"]["dp"] == row["source_same_interval"]["dp"]  # the same run, bit for bit
    with pytest.raises(CaseError, match="not a branch"):
        branch_stats(tmp_path / "b", runs, tmp_path / "out", log.append)


def test_a_stopped_fluidized_run_raises_and_the_command_exits_128_plus_the_signal(tmp_path, monkeypatch, capsys,
                                                                                   one_thread_and_a_bed_cache):
    import fluidbed.runner as runner
    import fluidbed.studies.similarity as validate

    monkeypatch.setattr(runner, "ensure_run", lambda *a, **k: {"action": "ran", "time": 0.007, "finished": False,
                                                                "stopped_by": "SIGINT"})
    with pytest.raises(ValidationStopped, match=r"stopped by a signal \(SIGINT\) at t = 0.007 s"):
        fluidized_run(1.0, "fluid", 1.2, 0.006, 0.004, TINY_BED, tmp_path / "run", lambda m: None)

    def stopped(*a, **k):
        raise ValidationStopped(tmp_path / "run", 0.007, "SIGTERM")

    monkeypatch.setattr(validate, "validate_similarity", stopped)
    assert main(["validate", "similarity", "-o", str(tmp_path / "report"), "-q"]) == 128 + 15
    assert "run the same command again to continue" in capsys.readouterr().err


@pytest.mark.parametrize("bad", ["1", "1=0", "x=5", "0.5=5", "1=nan"])
def test_window_option_is_checked(bad, capsys):
    assert main(["validate", "similarity", "--window", bad, "-q"]) == 2
    assert f"--window {bad}: expected K=SECONDS" in capsys.readouterr().err


def test_the_command_line_chooses_the_scales_methods_and_bed(tmp_path, monkeypatch):
    """--K, --method, --set and --no-umf-box reach the study as its arguments; the defaults are the 2-D study's."""
    import fluidbed.studies.similarity as validate
    from fluidbed.studies.similarity import UMF_BED

    calls = []
    monkeypatch.setattr(validate, "validate_similarity",
                        lambda outdir, **kw: calls.append(kw) or {"checks": [], "all_pass": True})
    out = str(tmp_path / "report")
    assert main(["validate", "similarity", "-o", out, "-q", "--K", "2", "--K", "1", "--method", "fluid",
                 "--set", "gas.ny=5", "--set", "particles.diameter=0.002", "--no-umf-box"]) == 0
    assert main(["validate", "similarity", "-o", out, "-q"]) == 0
    three_d, default = calls
    assert three_d["Ks"] == [1.0, 2.0] and three_d["methods"] == ("fluid",)
    assert three_d["bed"] == {"ny": 5, "diameter": 0.002} and three_d["umf_bed"] is None
    assert default["Ks"] == (1.0, 2.0, 4.0) and default["methods"] == ("fluid", "drag")
    assert default["bed"] == {} and default["umf_bed"] == UMF_BED


def test_a_changed_study_needs_its_own_report_folder(capsys, monkeypatch, tmp_path):
    """Without -o a changed study would write over the reference study's report: refused."""
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "similarity", "-q", "--set", "gas.ny=5", "--K", "1", "--K", "2"]) == 2
    assert "--K, --set change the study: give its report folder with -o DIR" in capsys.readouterr().err
    assert not (tmp_path / "docs").exists()


@pytest.mark.parametrize("args, message", [
    (["--set", "contact.stiffness=1600"], "contact.stiffness: not a key of the study's bed (allowed: particles.diameter"),
    (["--set", "gas=5"], "--set gas=5: expected TABLE.KEY=VALUE"),
    (["--K", "2", "--K", "4"], "K = 1 (the reference) must be among them"),
])
def test_bad_study_options_are_refused_before_anything_runs(args, message, tmp_path, capsys):
    assert main(["validate", "similarity", "-o", str(tmp_path / "report"), "-q", *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "report").exists()


def test_a_3d_bed_is_a_3d_gas_case_and_its_report_says_so(tmp_path):
    """gas.ny > 1 makes every case of the study a 3-D gas; the report names the 3-D grid, its counts and method."""
    from fluidbed.studies.similarity import summarise, write_report

    bed = {"diameter": 2e-3, "lx": 0.064, "ly": 0.064, "count": 24000, "nx": 5, "ny": 5, "nz": 16}
    case = similarity_case(2.0, "fluid", 1.3, bed)
    assert (case.gas.nx, case.gas.ny, case.gas.nz, case.particles.count) == (5, 5, 16, 24000)
    assert scale(case).count == 3000
    runs = {(1.0, "both"): _fake_run(1.0, "both", 330.0, 1.30, 700.0),
            (2.0, "fluid"): _fake_run(2.0, "fluid", 333.0, 1.32, 40.0)}
    runs[(1.0, "both")]["count"], runs[(2.0, "fluid")]["count"] = 24000, 3000
    results = summarise(runs, ("fluid",), 1.086, dict(REAL_BED, **bed), 0.15)
    _add_run_details(results, u0=2.6)
    write_report(results, tmp_path)
    readme = (tmp_path / "README.md").read_text()
    assert "one small bed at K = 1 and 2 gives" in readme and "with the method `fluid`" in readme
    assert "24,000 of them (N_L = N_O/K³: 3,000 at K = 2)" in readme
    assert "gas grid 5 × 5 × 16 (cells 12.8 mm wide, 12.5 mm high), 12.8 mm deep: a 3-D gas" in readme
    assert "both methods" not in readme and "benchmarks/" not in readme
    assert "2 mm glass in air, 24,000 real particles, 0.064 × 0.064 × 0.2 m, gas grid 5 × 5 × 16" in (
        tmp_path / "timing.md").read_text()
