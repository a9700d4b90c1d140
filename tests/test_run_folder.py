"""The run folder (:class:`fluidbed.io.run_folder.RunFolder`): the same-case rule, how far a run is, and the
legs of a real tiny run -- a start, a resume and a branch -- as JSON lines whose sum is the run's cost."""

import json

import numba
import pytest

from small_cases import small_case_dict

from fluidbed.case import CaseError, case_from_dict
from fluidbed.io.checkpoint import write_checkpoint
from fluidbed.io.run_folder import RunFolder, RunFolderError
from fluidbed.runner import branch_run, ensure_run, resume_run, run_case


@pytest.fixture(scope="module", autouse=True)
def bed_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FLUIDBED_CACHE", str(tmp_path_factory.mktemp("beds")))
        n = numba.get_num_threads()
        numba.set_num_threads(1)
        yield
        numba.set_num_threads(n)


def small(**tables):
    """The small bed of the tests with short frame intervals; ``tables`` update its tables."""
    data = small_case_dict(time={"settle_time": 0.05, "frame_interval": 0.01, "particle_frame_interval": 0.01})
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return case_from_dict(data)


# ---------------------------------------------------------------------------------------------- the same case
@pytest.mark.parametrize("tables, keys", [
    ({"contact": {"stiffness": 1600.0}}, ["contact.stiffness"]),     # physics: another case
    ({"gas": {"drag": "di_felice"}}, ["gas.drag"]),
    ({"time": {"frame_interval": 0.02}}, ["time.frame_interval"]),   # what the run writes: another case too
    ({"output": {"checkpoint_minutes": 0.5}}, ["output.checkpoint_minutes"]),
    ({"time": {"t_end": 9.0}}, []),                                  # how far it runs: the same case
])
def test_the_same_case_is_every_key_but_t_end_and_device(tmp_path, tables, keys):
    folder = RunFolder(tmp_path / "run")
    folder.path.mkdir()
    folder.write_case(small())
    other = small(**tables)
    assert [k for k, _, _ in folder.differences(other)] == keys
    assert folder.differences(case_from_dict(dict(json.loads(other.model_dump_json()), device="cuda"))) == \
        folder.differences(other)  # a run may go on on another device
    assert folder.startable(other) == (not keys)  # no checkpoint yet: a start of the same case starts again
    if keys:
        with pytest.raises(CaseError, match=rf"{keys[0]} = .* in the run, .* requested"):
            folder.state(other)
    else:
        assert folder.state(other) == "new"


def test_the_state_of_a_folder(tmp_path):
    case = small()
    folder = RunFolder(tmp_path / "run")
    assert folder.is_empty() and folder.state(case) == "new"
    folder.path.mkdir()
    (folder / "notes.txt").write_text("x")
    with pytest.raises(FileNotFoundError, match="not a fluidbed run folder"):
        folder.state(case)
    (folder / "notes.txt").unlink()
    folder.write_case(case)
    assert folder.state(case) == "new"  # stopped before its first checkpoint
    write_checkpoint(folder / folder.CHECKPOINT, {"time": 0.5})
    assert folder.checkpoint_time() == 0.5
    assert folder.state(case, t_end=0.5) == "done" and folder.state(case, t_end=0.6) == "partial"
    (folder / folder.CHECKPOINT).write_bytes(b"torn")
    assert folder.state(case, t_end=0.4) == "partial"  # the resume says why it cannot
    with pytest.raises(CaseError, match="contact.stiffness"):
        folder.state(small(contact={"stiffness": 1600.0}))


# ---------------------------------------------------------------------------------------------- the legs
def test_a_start_a_resume_and_a_branch_record_their_legs(tmp_path):
    run, branch = RunFolder(tmp_path / "run"), RunFolder(tmp_path / "branch")
    first = run_case(small(), run.path, t_end=0.02, progress=False, figures=False)
    (leg,) = run.legs()
    assert leg["kind"] == "run" and leg["end"] == "finished" and leg["t_start"] == 0.0
    assert leg["t_end"] == first["time"] and leg["dem_steps"] == first["dem_steps"] > 0
    assert leg["particles"] == first["particles"] == 300 and leg["wall_s"] > 0 and leg["bed_wall_s"] >= 0
    assert leg["particle_steps_per_s"] == pytest.approx(300 * leg["dem_steps"] / leg["wall_s"])
    assert leg["device"] == "cpu" and leg["date"] <= leg["end_date"] and "source" not in leg
    assert run.branch_origin() is None

    second = resume_run(run.path, t_end=0.03, progress=False, figures=False)
    legs = run.legs()
    assert [x["kind"] for x in legs] == ["run", "resume"] and legs[0] == leg  # a resume adds a line
    assert legs[1]["t_start"] == pytest.approx(first["time"], abs=1e-12) and legs[1]["t_end"] == second["time"]
    assert ensure_run(small(), run.path, t_end=0.03, progress=False)["action"] == "none"
    assert len(run.legs()) == 2  # nothing ran, nothing recorded

    cost = run.cost()
    assert cost["open_legs"] == 0 and cost["legs"] == legs
    assert cost["wall_s"] == pytest.approx(sum(x["wall_s"] for x in legs))
    assert cost["simulated_s"] == pytest.approx(second["time"], abs=1e-12)  # the legs join up: 0 to the end
    assert cost["bed_wall_s"] == legs[0]["bed_wall_s"]
    assert cost["wall_per_simulated_s"] == pytest.approx(cost["wall_s"] / cost["simulated_s"])

    with pytest.raises(CaseError, match=r"gas\.ny = 3 requested, 1 in .*: a branch keeps its source's gas in 2-D "
                                        r"\(allowed: 1\); start a new run for the other"):
        branch_run(run.path, small(gas={"ny": 3}), branch.path, t_end=0.04, progress=False, figures=False)
    changed = small(walls={"friction": 0.0})
    branched = branch_run(run.path, changed, branch.path, t_end=0.04, progress=False, figures=False)
    (b,) = branch.legs()
    assert b["kind"] == "branch" and b["source"] == str(run.path) and b["end"] == "finished"
    assert b["t_start"] == run.checkpoint_time() == legs[1]["t_end"] and b["t_end"] == branched["time"]
    assert b["changes"] == [["walls.friction", 0.3, 0.0]] and b["bed_wall_s"] == 0.0
    assert branch.branch_origin() == (run.path, b["t_start"], "walls.friction 0.3 -> 0.0")
    assert branch.cost()["simulated_s"] == pytest.approx(branched["time"] - b["t_start"])
    assert "branched from" in (branch / branch.LOG).read_text()  # the log is still there to read

    with open(run / run.LEGS, "a") as f:  # a leg that began and never ended (a killed process)
        f.write(json.dumps(dict(legs[1], kind="resume", t_start=second["time"], end="running")) + "\n")
    killed = run.cost()
    assert killed["open_legs"] == 1 and killed["legs"] == legs and killed["wall_s"] == cost["wall_s"]


def test_a_folder_from_before_the_cost_records_says_so(tmp_path):
    folder = RunFolder(tmp_path / "old")
    folder.path.mkdir()
    folder.write_case(small())
    folder.log("fluidbed 0.1.0: case small, K = 1, method fluid, t_end = 0.05 s")
    for ask in (folder.cost, folder.branch_origin):
        with pytest.raises(RunFolderError, match="predates the cost records"):
            ask()
    (folder / folder.LEGS).write_text(json.dumps({"kind": "resume", "t_start": 1.0, "end": "finished"}) + "\n")
    with pytest.raises(RunFolderError, match="begins with a 'resume' leg: the legs before it predate"):
        folder.cost()
    with pytest.raises(FileNotFoundError, match="not a fluidbed run folder"):
        RunFolder(tmp_path / "nothing").cost()
