"""A run of a case into its output folder, and its resumption.

Output folder (self-describing: everything needed to read, analyse or continue the run)::

    RUN/
      case.resolved.toml   the case as run (every default written out)
      scale.json           the similarity law's numbers: real against virtual bed
      frames.h5            gas and particle frames, bed series, with units and the resolved and
                           scaled case as attributes (see fluidbed.io.frames; read_frames reads it)
      checkpoint.npz       the exact state to resume from (written atomically)
      vtk/                 ParaView files, with [output] vtk = true (see fluidbed.io.vtk)
      log.txt              what ran, how fast, how it ended
      summary.json         the run's numbers
      figures/             PNGs

A run writes a checkpoint right after the bed is ready, then every ``output.checkpoint_minutes``
of wall-clock time, on SIGINT/SIGTERM and at the end (inside a gas step where the run stopped in one:
see :meth:`fluidbed.simulation.Simulation.run`); ``resume_run`` (``fluidbed run --resume RUN``) continues
from it, and ``branch_run`` (``fluidbed run --from RUN``) starts a new run from it with some
parameters changed. A run stopped before its first checkpoint (a signal while the bed was being
made) is started again in its folder by ``resume_run`` or by the call that made it. One process at
a time works in a folder (an advisory lock on ``RUN/.lock``; :func:`working_pid` tells whether one does).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sys
import time as wallclock
import tomllib
from pathlib import Path

import numpy as np
import tomli_w

from . import __version__
from .bed import PackedBed
from .case import Case, CaseError, case_differences, case_from_dict
from .correlations import bed_weight_pressure_drop, umf_wen_yu
from .io.checkpoint import CheckpointError, read_checkpoint
from .interrupt import Interrupted, signal_of
from .io.frames import FrameWriteError
from .similarity import report
from .simulation import (
    CheckpointReporter,
    FrameReporter,
    ProgressReporter,
    Simulation,
    SimulationUnstable,
    StepProgress,
    resume_simulation,
)

__all__ = ["default_outdir", "run_case", "resume_run", "branch_run", "ensure_run", "check_run_case", "measured_cost",
           "branch_origin", "run_folder_case", "working_pid", "RunFolderBusy", "BRANCH_FIXED"]

CHECKPOINT = "checkpoint.npz"
FRAMES = "frames.h5"
CASE_FILE = "case.resolved.toml"


class RunFolderBusy(FileExistsError):
    """Another process is working in the run folder."""


RUNS = Path("runs")
"""Where runs go by default: ``runs/NAME`` in the current directory, so that a run folder never
has the name of an embedded case."""


def default_outdir(case: Case) -> Path:
    """A new folder named after the case under ``runs/`` (runs/name, runs/name-2, runs/name-3, ...)."""
    base = RUNS / case.name
    if not base.exists():
        return base
    k = 2
    while (RUNS / f"{case.name}-{k}").exists():
        k += 1
    return RUNS / f"{case.name}-{k}"


def _log(outdir: Path, message: str) -> None:
    with open(outdir / "log.txt", "a", encoding="utf-8") as f:
        f.write(f"{wallclock.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")


def _resolved_toml(case: Case) -> str:
    data = json.loads(case.model_dump_json(exclude_none=True))
    return tomli_w.dumps(data)


def _lock(outdir: Path):
    """Hold an advisory lock on RUN/.lock for this process's lifetime (released when it dies)."""
    import fcntl

    f = open(outdir / ".lock", "a+")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        pid = f.read().strip() or "?"
        f.close()
        raise RunFolderBusy(f"{outdir}: another fluidbed process (pid {pid}) is working in this run folder") from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


def working_pid(outdir: str | Path) -> int | None:
    """The pid of another process working in the run folder (holding ``RUN/.lock``), or None."""
    import fcntl

    try:
        f = open(Path(outdir) / ".lock")
    except OSError:
        return None
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            text = f.read().strip()
            pid = int(text) if text.isdigit() else -1
            return None if pid == os.getpid() else pid
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return None


def _interrupted(outdir: Path, exc: KeyboardInterrupt) -> Interrupted:
    """The :class:`Interrupted` to raise for a signal outside the time loop, saying how to go on (logged)."""
    signum = signal_of(exc)
    name = signal.Signals(signum).name
    checkpoint = outdir / CHECKPOINT
    if checkpoint.exists():
        message = f"stopped by a signal ({name}); {_kept(checkpoint)}: resume with --resume {outdir}"
    else:
        message = (f"stopped by a signal ({name}) before the first checkpoint (while the bed was being made); "
                   f"start it again with --resume {outdir} or the same command")
    _log(outdir, message)
    return Interrupted(signum, f"{outdir}: {message}")


def _check_t_end(t_end: float | None) -> None:
    if t_end is not None and not (np.isfinite(t_end) and 0.0 < t_end <= 1.0e6):
        raise CaseError(f"--t-end = {t_end}: out of range (allowed: a number > 0 and <= 1e+06, in s)")


def _with_t_end(case: Case, t_end: float | None) -> Case:
    """``case`` with ``time.t_end`` set to ``t_end`` [s] (the case itself for None): a run records the end it
    runs to in its case.resolved.toml, so that ``--resume`` without ``--t-end`` goes there."""
    if t_end is None or t_end == case.time.t_end:
        return case
    data = json.loads(case.model_dump_json(exclude_none=True))
    data["time"]["t_end"] = float(t_end)
    return case_from_dict(data)


def run_case(case: Case, outdir: Path, t_end: float | None = None, progress: bool = True,
             use_cache: bool = True, figures: bool = True, stream=None) -> dict:
    """Scale, build, run and summarise ``case`` into ``outdir``: a new or empty folder, or one where a start
    of the same case stopped before its first checkpoint (it starts again there).

    Everything that can be checked before the run is checked first (:func:`fluidbed.checks.preflight`).
    Returns the summary (``finished`` False and ``stopped_by`` set when a signal stopped the run);
    raises SimulationUnstable, CheckpointError or FrameWriteError for a failed run, whose folder
    keeps its last good checkpoint. A KeyboardInterrupt (or :class:`fluidbed.interrupt.Interrupted`:
    SIGINT or SIGTERM outside the time loop) becomes an Interrupted whose message says how to go on.
    """
    from .checks import preflight

    _check_t_end(t_end)
    case = _with_t_end(case, t_end)
    scaled = preflight(case)
    outdir, lock = _new_folder(outdir, case)
    try:
        _write_case(outdir, case, scaled)
        t_end = case.time.t_end
        _log(outdir, f"fluidbed {__version__}: case {case.name}, K = {scaled.K:g}, method {scaled.method}, "
                     f"t_end = {t_end} s")
        _warn(outdir, scaled, stream)
        t0 = wallclock.monotonic()
        settle = StepProgress("making the packed bed (kept for later runs)", stream) if progress else None
        sim = Simulation(scaled, use_cache=use_cache, progress=settle)
        _log(outdir, f"packed bed of {sim.dem.n} particles ready in {wallclock.monotonic() - t0:.1f} s")
        return _drive(sim, outdir, t_end, progress, figures, stream=stream)
    except KeyboardInterrupt as exc:
        raise _interrupted(outdir, exc) from None
    finally:
        lock.close()


def resume_run(outdir: Path, t_end: float | None = None, progress: bool = True, figures: bool = True,
               stream=None, device: str | None = None) -> dict:
    """Continue the run in ``outdir`` from its checkpoint to ``t_end`` [s] (default: the end the run
    recorded, its case's ``time.t_end``: the ``--t-end`` it was started or last resumed with).

    A ``t_end`` given is recorded in the run folder's case. A run already at its end is left as it
    is: the summary it wrote is returned with ``already_finished`` True and its ``t_end``. A
    ``t_end`` before the checkpoint's time is refused (CaseError). ``device`` ("cpu" or "cuda")
    continues on another device than the run's (checkpoints are in one format for both); the run
    folder's case is updated to say so. A run that stopped before its first checkpoint is started
    again from its case (a branch from its source: :func:`branch_run`).
    """
    from .checks import preflight

    outdir = Path(outdir)
    _check_t_end(t_end)
    if outdir.is_dir() and (outdir / CASE_FILE).exists() and not (outdir / CHECKPOINT).exists():
        data = run_folder_case(outdir)
        if device is not None:
            data["device"] = device
        case = case_from_dict(data)
        origin = branch_origin(outdir)
        if origin is not None:
            return branch_run(origin[0], case, outdir, t_end=t_end, progress=progress, figures=figures,
                              stream=stream)
        return run_case(case, outdir, t_end=t_end, progress=progress, figures=figures, stream=stream)
    checkpoint = _checkpoint_of(outdir)
    lock = _lock(outdir)
    try:
        data = run_folder_case(outdir)
        recorded = case_from_dict(data).time.t_end
        changed = []
        if device is not None and device != data.get("device", "cpu"):
            data["device"] = device
            changed.append(f"continuing on device {device}")
        if t_end is not None and t_end != recorded:
            data["time"]["t_end"] = float(t_end)
            changed.append(f"t_end set to {t_end} s")
        case = case_from_dict(data)
        scaled = preflight(case)
        state = read_checkpoint(checkpoint)
        t_now, t_end = float(state["time"]), case.time.t_end
        if t_end < min(t_now, recorded) - 1e-9:  # the last step may overshoot the recorded end a little
            raise CaseError(f"--t-end = {t_end} s: the run in {outdir} is at t = {t_now:.6g} s already "
                            "(allowed: a later time)")
        finished = _finished_summary(outdir, t_now)
        if t_end <= t_now + 1e-9 and finished is not None:
            return dict(finished, already_finished=True, t_end=t_end)
        if changed:
            (outdir / CASE_FILE).write_text(_resolved_toml(case), encoding="utf-8")
            _log(outdir, "; ".join(changed))
        sim = Simulation(scaled, bed=_checkpoint_bed(state, checkpoint))
        frames = _frame_reporter(case, outdir)
        _keep_readable(frames, outdir)
        resume_simulation(sim, checkpoint, frames)
        _log(outdir, f"resumed at t = {sim.time:.6g} s towards t_end = {t_end} s")
        return _drive(sim, outdir, t_end, progress, figures, frames=frames, stream=stream)
    except KeyboardInterrupt as exc:
        raise _interrupted(outdir, exc) from None
    finally:
        lock.close()


def _finished_summary(outdir: Path, t_now: float) -> dict | None:
    """The summary.json of a run that finished at the checkpoint's time ``t_now`` [s], or None."""
    try:
        summary = json.loads((outdir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    done = isinstance(summary, dict) and summary.get("finished") is True
    return summary if done and abs(float(summary.get("time", -1.0)) - t_now) <= 1e-9 else None


BRANCH_FIXED = ("domain.", "particles.", "similarity.", "gas.enabled")
"""Keys (dotted prefixes) a branch keeps from its source: they fix the particles in the checkpoint and the domain."""


def branch_run(source: Path, case: Case, outdir: Path, t_end: float | None = None, progress: bool = True,
               figures: bool = True, stream=None) -> dict:
    """A new run of ``case`` in ``outdir``, started from the checkpoint of the run folder ``source``.

    ``case`` is the source's case with some keys changed (contact, walls, drag law, gas properties and
    grid, time step, output): a sensitivity run from the same developed bed, without a new start-up.
    The keys of :data:`BRANCH_FIXED` must be the source's. The time step is the new case's (so a new
    spring or ``time.steps_per_contact`` takes effect); a new gas grid gets the checkpoint's gas
    fields interpolated onto it (:func:`fluidbed.coupling.regrid_gas_state`); everything else --
    particles, contact history, simulated time -- is the checkpoint's. Frames start at the checkpoint's
    time; the log names the source and the changed keys. Without changes the branch continues the
    source exactly as ``resume_run`` would (bit for bit with one thread).
    """
    from .checks import preflight

    source = Path(source)
    _check_t_end(t_end)
    checkpoint = _checkpoint_of(source)
    source_case = case_from_dict(run_folder_case(source))
    changes = case_differences(case, source_case)
    fixed = [(k, new, old) for k, new, old in changes if k.startswith(BRANCH_FIXED)]
    if fixed:
        keys = "; ".join(f"{k} = {old!r} in {source}, {new!r} requested" for k, new, old in fixed)
        raise CaseError(f"a branch keeps the particles, the domain and the similarity settings of its source ({keys}); "
                        f"start a new run for these")
    case = _with_t_end(case, t_end)
    scaled = preflight(case)
    state = read_checkpoint(checkpoint)
    t_start = float(state["time"])
    t_end = case.time.t_end
    if t_end <= t_start:
        raise CaseError(f"--t-end = {t_end} s: the branch starts at the checkpoint's t = {t_start:.6g} s "
                        f"(allowed: a time after it)")
    outdir, lock = _new_folder(outdir, case)
    try:
        _write_case(outdir, case, scaled)
        changed = ", ".join(f"{k} {old!r} -> {new!r}" for k, new, old in changes) or "no keys changed"
        _log(outdir, f"fluidbed {__version__}: case {case.name}, K = {scaled.K:g}, method {scaled.method}, "
                     f"branched from {source} at t = {t_start:.6g} s ({changed}) towards t_end = {t_end} s")
        sim = Simulation(scaled, bed=_checkpoint_bed(state, checkpoint))
        dt = sim.dem.dt  # the new case's step; the checkpoint carries the source's
        try:
            sim.load_state_dict(state, regrid=True)
        except (KeyError, ValueError) as exc:
            raise CheckpointError(f"{checkpoint}: does not match the branch's case ({exc})") from None
        sim.dem.dt = dt
        _warn(outdir, scaled, stream)
        return _drive(sim, outdir, t_end, progress, figures, stream=stream)
    except KeyboardInterrupt as exc:
        raise _interrupted(outdir, exc) from None
    finally:
        lock.close()


def run_folder_case(outdir: Path) -> dict:
    """The case of a run folder (its ``case.resolved.toml``) as a dictionary."""
    path = Path(outdir) / CASE_FILE
    if not path.exists():
        raise FileNotFoundError(f"{outdir}: no {CASE_FILE}; this is not a fluidbed run folder")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise CaseError(f"{path}: not a readable case ({exc})") from None


def _checkpoint_of(outdir: Path) -> Path:
    if not outdir.is_dir():
        raise FileNotFoundError(f"{outdir}: no such run folder")
    checkpoint = outdir / CHECKPOINT
    if not checkpoint.exists():
        raise FileNotFoundError(f"{outdir}: no {CHECKPOINT} to start from (the run stopped before its first "
                                "checkpoint; start it again)")
    return checkpoint


def _checkpoint_bed(state: dict, checkpoint: Path) -> PackedBed:
    """A bed of the checkpoint's particles (any bed of the right size will do: the checkpoint overwrites it)."""
    try:
        return PackedBed(state["dem_pos"], state["dem_radius"])
    except KeyError as exc:
        raise CheckpointError(f"{checkpoint}: not a fluidbed checkpoint (no {exc})") from None


def _new_folder(outdir: Path, case: Case):
    """(folder, its lock) for a new run of ``case``: ``outdir`` made, or found empty, or holding a start of
    ``case`` that stopped before its first checkpoint (cleared but for its log, which goes on)."""
    outdir = Path(outdir)
    if outdir.exists() and not _startable(outdir, case):
        raise FileExistsError(f"{outdir}: the output folder exists and is not empty (use --resume to continue a run)")
    outdir.mkdir(parents=True, exist_ok=True)
    lock = _lock(outdir)
    try:
        if not _startable(outdir, case):  # another process started a run here meanwhile
            raise FileExistsError(f"{outdir}: the output folder exists and is not empty (use --resume to continue "
                                  "a run)")
        stale = [p for p in outdir.iterdir() if p.name not in (".lock", "log.txt")]
        if stale:
            _log(outdir, "starting again: the previous start stopped before its first checkpoint")
            for p in stale:
                shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
    except BaseException:
        lock.close()
        raise
    return outdir, lock


def _startable(outdir: Path, case: Case) -> bool:
    """``outdir`` is an empty folder, or holds a start of ``case`` that stopped before its first checkpoint."""
    if not outdir.is_dir():
        return False
    names = {p.name for p in outdir.iterdir()} - {".lock"}
    if not names:
        return True
    if CHECKPOINT in names or CASE_FILE not in names:
        return False
    try:
        differences = case_differences(case, case_from_dict(run_folder_case(outdir)))
    except CaseError:  # a case file torn by a kill at the very start
        return True
    return all(key == "device" for key, _, _ in differences)  # nothing ran on either device yet


def _warn(outdir: Path, scaled, stream=None) -> None:
    """Say, on ``stream`` (stderr) and in the log, when the gas cannot fluidize the bed (U0 < U_mf)."""
    from .similarity import fluidization_warning

    warning = fluidization_warning(scaled)
    if warning is not None:
        _log(outdir, f"warning: {warning}")
        print(f"fluidbed: warning: {warning}", file=stream or sys.stderr)


def _write_case(outdir: Path, case: Case, scaled) -> None:
    (outdir / CASE_FILE).write_text(_resolved_toml(case), encoding="utf-8")
    (outdir / "scale.json").write_text(json.dumps(report(scaled), indent=2), encoding="utf-8")


# ---------------------------------------------------------------------------- runs driven to a time
def check_run_case(case: Case, run_dir: str | Path) -> None:
    """Raise CaseError naming the differing keys when ``run_dir`` holds another case than ``case``."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise FileNotFoundError(f"{run_dir}: no such run folder")
    if not (run_dir / CASE_FILE).exists():
        raise FileNotFoundError(f"{run_dir}: not a fluidbed run folder (no {CASE_FILE}); choose another run folder")
    diff = case_differences(case, case_from_dict(run_folder_case(run_dir)))
    if diff:
        keys = "; ".join(f"{k} = {b!r} in the run, {a!r} requested" for k, a, b in diff)
        raise CaseError(f"{run_dir}: the run folder holds another case ({keys}); ask for the run's case "
                        "or choose another run folder")


def ensure_run(case: Case, run_dir: str | Path, t_end: float | None = None, progress: bool = True,
               figures: bool = True) -> dict:
    """Start, continue or leave the run of ``case`` in ``run_dir`` so that it reaches ``t_end`` [s].

    A new or empty folder gets a new run, and so does a folder with the same case
    (:func:`check_run_case`) whose run stopped before its first checkpoint; one with a checkpoint
    is resumed unless its checkpoint has reached ``t_end`` already, then it is left alone.
    ``t_end`` defaults to the case's ``time.t_end``. Returns {"action": "ran" | "resumed" | "none",
    "time" [s], "finished", "stopped_by" (the signal's name, or None)}.
    """
    run_dir = Path(run_dir)
    _check_t_end(t_end)
    t_end = case.time.t_end if t_end is None else float(t_end)
    if not run_dir.exists() or (run_dir.is_dir() and all(p.name == ".lock" for p in run_dir.iterdir())):
        summary, action = run_case(case, run_dir, t_end=t_end, progress=progress, figures=figures), "ran"
    else:
        check_run_case(case, run_dir)
        if not (run_dir / CHECKPOINT).exists():  # stopped before its first checkpoint: start it again
            summary, action = run_case(case, run_dir, t_end=t_end, progress=progress, figures=figures), "ran"
        else:
            time = float(read_checkpoint(run_dir / CHECKPOINT)["time"])
            if time >= t_end - 1e-9:
                return {"action": "none", "time": time, "finished": True, "stopped_by": None}
            summary = resume_run(run_dir, t_end, progress=progress, figures=figures, device=case.device)
            action = "resumed"
    return {"action": action, "time": summary["time"], "finished": summary["finished"],
            "stopped_by": summary.get("stopped_by")}


_BRANCH_LINE = re.compile(r"branched from (.+?) at t = (\S+) s \((.*)\) towards t_end")


def branch_origin(run_dir: str | Path) -> tuple[Path, float, str] | None:
    """(source run folder, branch time [s], the changes as logged) of a branch made by ``fluidbed run --from``,
    read from its log.txt; None for a folder that is not a branch."""
    log = Path(run_dir) / "log.txt"
    m = _BRANCH_LINE.search(log.read_text(encoding="utf-8")) if log.exists() else None
    return None if m is None else (Path(m[1]), float(m[2]), m[3])


_STAMP = r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d "
_NEW_LEG = re.compile(_STAMP + r"fluidbed \S+: case (?!.*branched from)")
_RESUMED = re.compile(_STAMP + r"(?:resumed|fluidbed \S+: case .*branched from .*) at t = (\S+) s ")
_BED = re.compile(_STAMP + r"packed bed of \d+ particles ready in (\S+) s")
_END = re.compile(_STAMP + r"(finished|stopped|failed)\b.*? at t = (\S+) s after (\S+) s wall time")


def measured_cost(log_text: str) -> dict:
    """Wall time per simulated second of a run from its ``log.txt``.

    A leg starts at a new run (t = 0), a resume ("resumed at t = X s") or a branch ("branched from
    RUN at t = X s") and ends at its "finished", "stopped by a signal" or "failed ... at t = X s
    after W s wall time" line; each leg adds its wall time W [s] and the simulated time it covered
    [s] (a part redone after a failure counts twice, as it cost twice). Making the bed is not in W
    and is reported apart (``bed_wall_s``). Legs without an end line (a killed process) are counted
    in ``open_legs``.
    """
    legs, start, bed, open_legs = [], None, 0.0, 0
    for line in log_text.splitlines():
        new, resumed = _NEW_LEG.match(line), _RESUMED.match(line)
        if new or resumed:
            open_legs += start is not None
            start = float(resumed[1]) if resumed else 0.0
        elif m := _BED.match(line):
            bed += float(m[1])
        elif (m := _END.match(line)) and start is not None:
            legs.append({"end": m[1], "t_start": start, "t_end": float(m[2]), "wall_s": float(m[3])})
            start = None
    open_legs += start is not None
    wall = sum(leg["wall_s"] for leg in legs)
    simulated = sum(leg["t_end"] - leg["t_start"] for leg in legs)
    return {"legs": legs, "wall_s": wall, "simulated_s": simulated, "bed_wall_s": bed, "open_legs": open_legs,
            "wall_per_simulated_s": wall / simulated if simulated > 0 else None}


def _frame_reporter(case: Case, outdir: Path) -> FrameReporter:
    vtk = None
    if case.output.vtk:
        from .io.vtk import VTKWriter
        vtk = VTKWriter(outdir / "vtk")
    return FrameReporter(outdir / FRAMES, case.time.frame_interval, case.time.particle_frame_interval, vtk=vtk)


def _keep_readable(frames: FrameReporter, outdir: Path) -> None:
    """A frame file a killed process left unreadable is moved aside (a new one starts at the checkpoint)."""
    path = frames.file.path
    if not path.exists():
        return
    try:
        frames.file.counts()
    except (FrameWriteError, OSError, KeyError) as exc:
        k = 1
        while (aside := outdir / f"frames.unreadable-{k}.h5").exists():
            k += 1
        os.replace(path, aside)
        message = (f"warning: {path} could not be read ({exc}); moved to {aside.name}, "
                   "new frames start at the checkpoint")
        _log(outdir, message)
        print(f"fluidbed: {message}", file=sys.stderr)


def _drive(sim: Simulation, outdir: Path, t_end: float, progress: bool, figures: bool,
           frames: FrameReporter | None = None, stream=None) -> dict:
    case = sim.scaled.case
    frames = frames or _frame_reporter(case, outdir)
    checkpoints = CheckpointReporter(outdir / CHECKPOINT, case.output.checkpoint_minutes, frames)
    steps0, wall0 = sim.dem.n_steps, wallclock.monotonic()
    try:
        sim.add_reporter(frames)
        sim.add_reporter(checkpoints)  # a new run: checks the filled bed and writes the first checkpoint
        if progress:
            sim.add_reporter(ProgressReporter(t_end, stream=stream))
        finished = sim.run(t_end)
        if sim.stop_reason is not None:  # a reporter stopped the run and a checkpoint was written
            raise FrameWriteError(f"{sim.stop_reason}; the run stopped: continue it with --resume {outdir}")
    except (SimulationUnstable, CheckpointError, FrameWriteError) as exc:
        wall = wallclock.monotonic() - wall0
        kept = _kept(outdir / CHECKPOINT)
        _log(outdir, f"failed at t = {sim.time:.6g} s after {wall:.1f} s wall time: {exc}; {kept}")
        summary = _summary(sim, outdir, wall, sim.dem.n_steps - steps0, False)
        summary["error"] = str(exc)
        _write_summary(outdir, summary)
        raise type(exc)(f"{exc}; {kept}") from None
    wall = wallclock.monotonic() - wall0
    summary = _summary(sim, outdir, wall, sim.dem.n_steps - steps0, finished)
    if not finished:
        summary["stopped_by"] = signal.Signals(sim.stop_signal).name
    _write_summary(outdir, summary)
    _log(outdir, ("finished" if finished else f"stopped by a signal ({summary['stopped_by']}); resume with --resume")
         + f" at t = {sim.time:.6g} s after {wall:.1f} s wall time")
    if figures and finished:
        try:
            from .analysis.figures import run_figures
            run_figures(outdir)
        except Exception as exc:  # noqa: BLE001 - the run is safe on disk; figures can be made again
            _log(outdir, f"warning: the figures failed: {type(exc).__name__}: {exc}")
            print(f"fluidbed: warning: the figures failed ({type(exc).__name__}: {exc}); "
                  f"the run itself is complete", file=sys.stderr)
    return summary


def _kept(checkpoint: Path) -> str:
    try:
        with np.load(checkpoint) as state:
            t = float(state["time"])
    except Exception:  # noqa: BLE001 - only for the message
        return "no checkpoint was written before the failure"
    return f"the last good checkpoint (t = {t:.6g} s) is kept in {checkpoint}"


def _write_summary(outdir: Path, summary: dict) -> None:
    tmp = outdir / ".summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    os.replace(tmp, outdir / "summary.json")


def _developed(outdir: Path) -> dict:
    """The developed bed's numbers from the run's bed series (all legs): the end of the start-up [s] and the
    means of ΔP [Pa] and of the bed height [m] after it (None when ΔP has not settled near the bed weight:
    :func:`fluidbed.analysis.flow.startup_end`)."""
    from .analysis.data import load_run
    from .analysis.flow import run_bed_signals

    try:
        signals = run_bed_signals(load_run(outdir, gas=False, particles=False))
    except (OSError, KeyError, ValueError):  # an unreadable frame file: the run's own error says why
        signals = None
    settled = signals is not None and signals.startup == "detected"
    return {"startup_end_s": signals.t_start if settled else None,
            "pressure_drop_Pa": signals.mean_pressure_drop if settled else None,
            "bed_height_m": signals.mean_bed_height if settled else None,
            "developed_pressure_drop_Pa": None if signals is None else signals.reference}


def _summary(sim: Simulation, outdir: Path, wall: float, steps: int, finished: bool) -> dict:
    scaled = sim.scaled
    case = scaled.case
    area = case.domain.lx * case.domain.ly
    weight = bed_weight_pressure_drop(float(np.sum(sim.dem.mass)), area)
    out = {
        "case": case.name,
        "K": scaled.K,
        "method": scaled.method,
        "particles": sim.dem.n,
        "time": sim.time,
        "finished": finished,
        "dem_steps": steps,
        "dt": sim.dem.dt,
        "wall_time_s": wall,
        "particle_steps_per_s": sim.dem.n * steps / wall if wall > 0 else None,
        "bed_weight_pressure_drop_Pa": weight,
        "u_mf_wen_yu": float(umf_wen_yu(scaled.drag_diameter, scaled.particle_density, scaled.gas_density,
                                        scaled.gas_viscosity)),
        "fluidbed_version": __version__,
    }
    if sim.gas is not None:
        out.update(_developed(outdir))
        out["pressure_drop_last_Pa"] = sim.pressure_drop()
        out["bed_height_last_m"] = sim.bed_height()
        balance = sim.coupling.momentum_balance()
        out["momentum_balance_Ns"] = {k: v.tolist() for k, v in balance.items()}
        # where this leg's wall time went, by the host's clock (on a GPU, queued kernels count where the
        # host waits for them); the gas steps per simulated second hardly change with K, so at large K
        # their cost, not the DEM's, sets the floor of the cost
        out["wall_time_by_part_s"] = dict(sim.coupling.timing)
    return out
