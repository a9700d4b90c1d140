"""Parameter sweeps on Dask distributed: the sweep file, its expansion, and real LocalClusters of two
worker processes running tiny beds (a sweep completes; a killed worker's case resumes; a broken case
is reported and the rest finish; a finished sweep is not run again)."""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from fluidbed.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, build_parser, cmd_sweep, main  # noqa: E402
from fluidbed.runner import run_case  # noqa: E402
from fluidbed.sweep import SweepError, collect_statistics, load_sweep, run_sweep, sweep_from_dict  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "sweep_small.toml"

BASE = {
    "name": "tiny",
    "domain": {"lx": 0.04, "ly": 0.012, "lz": 0.15},
    "particles": {"diameter": 4.0e-3, "density": 2700.0, "count": 150},
    "gas": {"u0": 1.5, "nx": 4, "nz": 12},
    "time": {"settle_time": 0.05, "frame_interval": 0.005, "particle_frame_interval": 0.01},
}


def sweep_data(parameters, **extra):
    data = {"name": "t", "base": BASE, "t_end": 0.03, "set": {"output.checkpoint_minutes": 0.002},
            "parameters": parameters}
    data.update(extra)
    return data


def read_table(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------------------------- no cluster
def test_product_zip_ranges_and_ids():
    s = sweep_from_dict(sweep_data({"gas.u0": [1.0, 2.0], "similarity.K": {"start": 1, "stop": 2, "num": 3},
                                    "gas.drag": ["gidaspow", "di_felice"]}))
    assert len(s.cases) == len(s.rows) == 12
    assert s.cases[0].id == "gas.u0=1__similarity.K=1__gas.drag=gidaspow"
    assert s.cases[3].id == "gas.u0=1__similarity.K=1.5__gas.drag=di_felice"
    assert s.cases[3].case.similarity.K == 1.5 and s.cases[3].case.gas.drag == "di_felice"
    assert s.cases[0].case.time.t_end == 0.03 and s.cases[0].case.output.checkpoint_minutes == 0.002
    again = sweep_from_dict(sweep_data({"gas.u0": [1.0, 2.0], "similarity.K": {"start": 1, "stop": 2, "num": 3},
                                        "gas.drag": ["gidaspow", "di_felice"]}))
    assert [c.id for c in again.cases] == [c.id for c in s.cases]  # deterministic

    z = sweep_from_dict(sweep_data({"gas.u0": {"start": 0.5, "stop": 1.5, "step": 0.5},
                                    "walls.friction": [0.1, 0.2, 0.3]}, mode="zip"))
    assert [c.id for c in z.cases] == ["gas.u0=0.5__walls.friction=0.1", "gas.u0=1__walls.friction=0.2",
                                       "gas.u0=1.5__walls.friction=0.3"]
    # a zipped group inside a product, nested parameter tables, analysis variants sharing a run
    g = sweep_from_dict(sweep_data({"gas": {"u0": [1.0, 2.0], "drag": ["gidaspow", "beetstra"]},
                                    "similarity.K": [1, 1.5], "analysis.threshold": [0.7, 0.8]},
                                   zip=[["gas.u0", "gas.drag"]], analysis={"height": 0.05}))
    assert len(g.cases) == 4 and len(g.rows) == 8
    assert g.rows[1].id == "gas.u0=1__gas.drag=gidaspow__similarity.K=1__analysis.threshold=0.8"
    assert g.rows[1].case_id == g.rows[0].case_id
    assert g.rows[1].analysis_options == {"figures": False, "movie": False, "height": 0.05, "threshold": 0.8}


@pytest.mark.parametrize("data, message", [
    (sweep_data({"gas.uo": [1.0]}), "did you mean 'gas.u0'"),
    (sweep_data({"gas.u0": 1.0}), "give a list of values"),
    (sweep_data({"gas": {"u0": [1.0, 2.0]}, "similarity.K": [1, 2, 3]}, mode="zip"), "lists of one length"),
    (sweep_data({"analysis.treshold": [0.7]}, analysis={}), "did you mean 'analysis.threshold'"),
    (sweep_data({"analysis.threshold": [0.7]}), "need the analysis"),
    (sweep_data({"gas.u0": {"start": 1, "stop": 0, "step": 0.5}}), "does not lead"),
    (sweep_data({"walls": [0.1]}), "is a table"),
    (sweep_data({"gas.u0": [1.0, 1]}), "two rows have the id 'gas.u0=1'"),
    (sweep_data({"gas.u0": [0.1, 0.10000000000001]}), "the same in a case id"),
    (sweep_data({}, parameter={"gas.u0": [1.0]}), "did you mean 'parameters'"),
    (sweep_data({}, base="no_such_case"), "neither a case file nor an embedded case"),
    (sweep_data({}, table={"statistics": ["analysis.bed.mean_pressure_drop"]}), "needs the analysis"),
])
def test_bad_sweep_files(data, message):
    with pytest.raises(SweepError, match=message.replace("(", r"\(").replace(".", r"\.")):
        sweep_from_dict(data)


def test_bad_sweep_file_exit_code_and_cli_arguments(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('base = "tsuji_small"\n[parameters]\n"gas.u0" = [1.0]\n"similarity.k" = [2]\n')
    assert main(["sweep", str(path), "--workers", "2"]) == EXIT_BAD_INPUT
    assert "similarity.K" in capsys.readouterr().err
    assert main(["sweep", str(EXAMPLE), "--workers", "0"]) == EXIT_BAD_INPUT
    assert capsys.readouterr().err == "fluidbed: error: --workers must be at least 1\n"
    args = build_parser().parse_args(["sweep", "s.toml", "--scheduler", "tcp://127.0.0.1:8786", "--workers", "3"])
    assert (args.sweep, args.scheduler, args.workers, args.quiet) == ("s.toml", "tcp://127.0.0.1:8786", 3, False)
    assert args.func is cmd_sweep


def test_example_sweep_file_expands(tmp_path):
    s = load_sweep(EXAMPLE, output=tmp_path / "out")
    assert len(s.cases) == 8 and s.analysis and all(c.error is None for c in s.cases)
    assert s.output == (tmp_path / "out").absolute()


def test_statistics_lookup(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"pressure_drop_Pa": 12.5, "finished": True}))
    (tmp_path / "scale.json").write_text(json.dumps({"K": 2.0}))
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "summary.json").write_text(json.dumps(
        {"bed": {"mean_pressure_drop": 11.0}, "bubbles_other_thresholds": {"0.85": {"frequency": 3.0}}}))
    got = collect_statistics(tmp_path, tmp_path / "a", [
        "pressure_drop_Pa", "summary.finished", "scale.K", "analysis.bed.mean_pressure_drop", "bed.mean_pressure_drop",
        "analysis.bubbles_other_thresholds.0.85.frequency", "analysis.nothing"])
    assert list(got.values()) == [12.5, True, 2.0, 11.0, 11.0, 3.0, None]


# ---------------------------------------------------------------------------------------------- clusters
@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """A private bed cache for this module (the workers inherit it) and numba compiled on disk
    (cache=True) before any worker starts, so that no worker pays for the compilation."""
    old = os.environ.get("FLUIDBED_CACHE")
    os.environ["FLUIDBED_CACHE"] = str(tmp_path_factory.mktemp("beds"))
    case = sweep_from_dict(sweep_data({})).base
    run_case(case, tmp_path_factory.mktemp("warm") / "run", progress=False, figures=False)
    yield
    if old is None:
        os.environ.pop("FLUIDBED_CACHE", None)
    else:
        os.environ["FLUIDBED_CACHE"] = old


@pytest.fixture(scope="module")
def client(warm):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           env={"NUMBA_NUM_THREADS": "1"})
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_small_sweep_completes_then_rerun_does_nothing(warm, tmp_path, capsys):
    path = tmp_path / "small.toml"
    out = tmp_path / "out"
    data = sweep_data({"gas.u0": [1.0, 2.5], "similarity.K": [1, 1.5], "analysis.threshold": [0.7, 0.8]},
                      analysis={"height": 0.05, "min_diameter": 0.0},
                      table={"statistics": ["pressure_drop_last_Pa", "analysis.bed.mean_pressure_drop",
                                            "analysis.bubbles.threshold"]})
    import tomli_w

    path.write_text(tomli_w.dumps(data))
    assert main(["sweep", str(path), "--workers", "2", "-o", str(out)]) == EXIT_OK  # its own LocalCluster of 2
    err = capsys.readouterr().err
    assert "4/4 done, 0 running, 0 failed, 0 waiting" in err and "2 workers" in err

    rows = read_table(out / "results.csv")
    assert len(rows) == 8 and all(r["status"] == "done" for r in rows)
    assert {r["case_id"] for r in rows} == {f"gas.u0={u}__similarity.K={k}__analysis.threshold={t}"
                                            for u in ("1", "2.5") for k in ("1", "1.5") for t in ("0.7", "0.8")}
    for r in rows:
        assert float(r["pressure_drop_last_Pa"]) > 0 and float(r["analysis.bed.mean_pressure_drop"]) > 0
        assert float(r["analysis.bubbles.threshold"]) == float(r["analysis.threshold"])
        folder = out / r["folder"]
        assert json.loads((folder / "summary.json").read_text())["finished"] is True
        assert (folder / f"analysis-analysis.threshold={r['analysis.threshold']}" / "summary.json").exists()
    assert (out / "results.png").stat().st_size > 10_000
    cases = json.loads((out / "sweep.json").read_text())["cases"]
    assert len(cases) == 4 and all(c["status"] == "done" for c in cases)

    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/summary.json")}
    t0 = time.monotonic()
    again = run_sweep(path, output=out, progress=False)  # no cluster is even started
    assert time.monotonic() - t0 < 10
    assert again.exit_code == EXIT_OK and again.n_skipped == 4 and again.n_ran == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/summary.json")} == stamps
    assert [r["pressure_drop_last_Pa"] for r in read_table(out / "results.csv")] == [r["pressure_drop_last_Pa"]
                                                                                     for r in rows]


def test_broken_case_is_reported_and_the_rest_finish(client, tmp_path):
    # 2000 particles do not fit the box, K = 5 makes a particle wider than it and a spring of 1 N/m cannot
    # carry the bed: all found when the sweep is expanded; 60 m/s through a box without a lid blows the
    # particles out of it: found on the worker, while it runs
    s = sweep_from_dict(sweep_data({"particles.count": [150, 2000, 150, 150, 150], "similarity.K": [1, 1, 5, 1, 1],
                                    "contact.stiffness": [800, 800, 800, 1, 800],
                                    "gas.u0": [1.5, 1.5, 1.5, 1.5, 60.0],
                                    "domain.lid": [True, True, True, True, False]}, mode="zip",
                                   table={"statistics": ["pressure_drop_last_Pa"]}),
                        output=tmp_path / "out")
    events = []
    outcome = run_sweep(s, client=client, progress=False, timeout=120,
                        on_event=lambda kind, case_id, info: events.append((kind, case_id)))
    assert outcome.exit_code == EXIT_FAILED
    by_id = {r["case_id"].replace("__contact.stiffness=800", "").replace("__gas.u0=1.5__domain.lid=true", ""): r
             for r in outcome.rows}
    good = by_id["particles.count=150__similarity.K=1"]
    assert good["status"] == "done" and good["error"] is None and good["pressure_drop_last_Pa"] > 0, good
    fill = by_id["particles.count=2000__similarity.K=1"]
    assert fill["status"] == "failed" and "particles.count" in fill["error"] and "do not fit" in fill["error"]
    big = by_id["particles.count=150__similarity.K=5"]
    assert big["status"] == "failed" and "domain.ly" in big["error"]
    soft = by_id["particles.count=150__similarity.K=1__contact.stiffness=1"]
    assert soft["status"] == "failed" and "contact.stiffness = 1 N/m: too soft" in soft["error"], soft
    blown = by_id["particles.count=150__similarity.K=1__gas.u0=60__domain.lid=false"]
    assert blown["status"] == "failed" and "left the domain" in blown["error"], blown  # SimulationUnstable
    assert ("start", blown["case_id"]) in events
    assert ("start", fill["case_id"]) not in events and ("start", soft["case_id"]) not in events
    table = {r["case_id"]: r for r in read_table(outcome.table)}
    assert table[fill["case_id"]]["error"] == fill["error"] and table[fill["case_id"]]["status"] == "failed"
    assert float(table[good["case_id"]]["pressure_drop_last_Pa"]) > 0


def test_killed_worker_case_resumes_from_checkpoint(client, tmp_path):
    out = tmp_path / "out"
    s = sweep_from_dict(sweep_data({"gas.u0": [1.0, 2.0]}, t_end=0.6), output=out)
    victim = s.cases[0].id
    killed: dict = {}
    worker_pids = set(client.run(os.getpid).values())

    def killer(pid):
        checkpoint = out / victim / "checkpoint.npz"
        deadline = time.monotonic() + 60
        while not checkpoint.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        first = checkpoint.stat().st_mtime_ns  # the one written when the bed is ready, at t = 0
        while checkpoint.stat().st_mtime_ns == first and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)
        folder = out / victim
        if (folder / "summary.json").exists():
            killed["too_late"] = True
            return
        os.kill(pid, signal.SIGKILL)
        killed["pid"] = pid

    def on_event(kind, case_id, info):
        if kind == "start" and case_id == victim and not killed.get("started"):
            killed["started"] = True
            assert info["pid"] in worker_pids
            threading.Thread(target=killer, args=(info["pid"],), daemon=True).start()

    outcome = run_sweep(s, client=client, progress=False, on_event=on_event, timeout=150)
    assert "pid" in killed, killed
    assert outcome.exit_code == EXIT_OK, outcome.rows
    assert all(r["status"] == "done" for r in outcome.rows) and len(outcome.rows) == 2
    summary = json.loads((out / victim / "summary.json").read_text())
    assert summary["finished"] is True and summary["time"] >= 0.6 - 1e-9
    log = (out / victim / "log.txt").read_text()
    assert "resumed at t = " in log, log
    resumed_at = float(log.split("resumed at t = ")[1].split()[0])
    assert 0.0 < resumed_at < 0.6
    info = {c["id"]: c for c in json.loads(outcome.summary.read_text())["cases"]}
    assert info[victim]["resumed"] is True and info[victim]["pid"] != killed["pid"]
