"""The run folder: its files, its case, the rule for "the same case", how far its run is, and its cost.

A run folder (self-describing: everything needed to read, analyse or continue the run)::

    RUN/
      case.resolved.toml   the case as run (every default written out; time.t_end: the end it runs to)
      scale.json           the similarity law's numbers: real against virtual bed
      frames.h5            gas and particle frames, bed series, with units and the resolved and
                           scaled case as attributes (see fluidbed.io.frames; read_frames reads it)
      checkpoint.npz       the exact state to resume from (written atomically)
      vtk/                 ParaView files, with [output] vtk = true (see fluidbed.io.vtk)
      legs.jsonl           one JSON object per leg of the run (a start, a resume, a branch): its cost
      log.txt              what ran, how fast, how it ended: for people to read (nothing parses it)
      summary.json         the numbers of the run's last leg
      figures/             PNGs

:class:`RunFolder` is the one place that knows these names and reads them back. ``legs.jsonl``
holds one line per leg, written when the leg begins (``"end": "running"``) and written over when
it ends; a line still "running" while no process works in the folder is a leg that was killed.
A line's keys (SI units)::

    kind                  "run" (a new run from t = 0), "resume" or "branch" (fluidbed run --from)
    date, end_date        when the leg began and ended (ISO 8601, local time with its offset)
    t_start, t_end        the simulated time the leg began and ended at [s]
    wall_s                wall time of the time loop [s] (making the bed is bed_wall_s, apart)
    bed_wall_s            wall time of making the packed bed [s] (0 for a resume or a branch)
    dem_steps, particles  DEM steps the leg made, particles of the run
    particle_steps_per_s  particles * dem_steps / wall_s [1/s]
    end                   "finished", "interrupted" (a signal), "failed", or "running"
    source, changes       (a branch) the source run folder and the keys changed: [[key, source value,
                          branch value], ...]
    device, fluidbed_version

One process at a time works in a folder (an advisory lock on ``RUN/.lock``: :meth:`RunFolder.lock`,
:meth:`RunFolder.working_pid`).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import time as wallclock
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import tomli_w

from .. import __version__
from ..case import Case, CaseError, case_differences, case_from_dict
from .checkpoint import CheckpointError

__all__ = ["RunFolder", "RunFolderBusy", "RunFolderError", "Leg", "resolved_toml"]

TIME_TOLERANCE = 1e-9
"""Two simulated times closer than this [s] are the same time (the last step may overshoot t_end a little)."""


class RunFolderBusy(FileExistsError):
    """Another process is working in the run folder."""


class RunFolderError(ValueError):
    """A run folder whose records cannot answer: its run began before fluidbed kept them."""


def resolved_toml(case: Case) -> str:
    """``case`` as the TOML of a run folder's ``case.resolved.toml`` (every default written out)."""
    return tomli_w.dumps(json.loads(case.model_dump_json(exclude_none=True)))


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def _line(record: dict) -> bytes:
    return (json.dumps(record, default=str) + "\n").encode()


@dataclass
class Leg:
    """A leg of a run in progress: its line in ``legs.jsonl`` (:meth:`RunFolder.begin_leg`), written over by
    :meth:`end`. ``bed_wall_s`` [s]: the wall time of making the packed bed, set by the run that makes it."""

    path: Path
    offset: int
    record: dict
    bed_wall_s: float = 0.0

    def end(self, end: Literal["finished", "interrupted", "failed"], t_end: float, wall_s: float, dem_steps: int,
            particles: int) -> dict:
        """Write the leg's line as ended at simulated time ``t_end`` [s] after ``wall_s`` [s] of time loop and
        ``dem_steps`` DEM steps of ``particles`` particles; returns the record."""
        self.record.update(end=end, end_date=_now(), t_end=float(t_end), wall_s=float(wall_s),
                           bed_wall_s=float(self.bed_wall_s), dem_steps=int(dem_steps), particles=int(particles),
                           particle_steps_per_s=particles * dem_steps / wall_s if wall_s > 0 else None)
        line = _line(self.record)
        with open(self.path, "r+b") as f:  # the folder's lock holder is the only writer: this is the last line
            f.truncate(self.offset)
            f.seek(self.offset)
            f.write(line)
        return self.record


class RunFolder:
    """A run folder at ``path`` (it need not exist yet): its file names, its case, its state, its legs.

    The same case (:meth:`differences`): every key of the resolved case but ``time.t_end`` (how far a
    run goes) and ``device`` (a run may go on on another device) -- the rule of
    :func:`fluidbed.case.case_differences`, for ``fluidbed run``, ``ensure_run``, the studies and the sweep.
    """

    CASE = "case.resolved.toml"
    SCALE = "scale.json"
    FRAMES = "frames.h5"
    CHECKPOINT = "checkpoint.npz"
    VTK = "vtk"
    LEGS = "legs.jsonl"
    LOG = "log.txt"
    SUMMARY = "summary.json"
    LOCK = ".lock"

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    # ----------------------------------------------------------------------------- the case
    def case_data(self) -> dict:
        """The folder's case (its ``case.resolved.toml``) as a dictionary."""
        path = self / self.CASE
        if not path.exists():
            raise FileNotFoundError(f"{self.path}: no {self.CASE}; this is not a fluidbed run folder")
        try:
            return tomllib.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise CaseError(f"{path}: not a readable case ({exc})") from None

    def case(self) -> Case:
        """The folder's case, validated."""
        return case_from_dict(self.case_data())

    def write_case(self, case: Case, scale_report: dict | None = None) -> None:
        """Write ``case`` as the folder's case, and ``scale_report`` (the similarity report) as its scale.json."""
        (self / self.CASE).write_text(resolved_toml(case), encoding="utf-8")
        if scale_report is not None:
            (self / self.SCALE).write_text(json.dumps(scale_report, indent=2), encoding="utf-8")

    def differences(self, case: Case) -> list[tuple[str, object, object]]:
        """(dotted key, value in ``case``, value in the folder's case) for each key where they differ; empty for
        the same case."""
        return case_differences(case, self.case())

    def check_case(self, case: Case) -> None:
        """Raise CaseError naming the differing keys when the folder holds another case than ``case``
        (FileNotFoundError when it is not a run folder)."""
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such run folder")
        if not (self / self.CASE).exists():
            raise FileNotFoundError(f"{self.path}: not a fluidbed run folder (no {self.CASE}); choose another "
                                    "run folder")
        diff = self.differences(case)
        if diff:
            keys = "; ".join(f"{k} = {b!r} in the run, {a!r} requested" for k, a, b in diff)
            raise CaseError(f"{self.path}: the run folder holds another case ({keys}); ask for the run's case "
                            "or choose another run folder")

    # ----------------------------------------------------------------------------- how far the run is
    def is_empty(self) -> bool:
        """No folder yet, or one holding nothing but a lock."""
        return not self.path.exists() or (self.path.is_dir() and all(p.name == self.LOCK for p in self.path.iterdir()))

    def startable(self, case: Case) -> bool:
        """An empty folder, or one holding a start of ``case`` that stopped before its first checkpoint (or whose
        case file a kill at the very start tore): a run of ``case`` may start (again) in it."""
        if not self.path.is_dir():
            return False
        names = {p.name for p in self.path.iterdir()} - {self.LOCK}
        if not names:
            return True
        if self.CHECKPOINT in names or self.CASE not in names:
            return False
        try:
            return not self.differences(case)
        except CaseError:  # a case file torn by a kill at the very start
            return True

    def checkpoint_time(self) -> float:
        """The simulated time [s] of the folder's checkpoint (CheckpointError when there is none or it is torn)."""
        try:
            with np.load(self / self.CHECKPOINT, allow_pickle=False) as state:
                return float(state["time"])
        except FileNotFoundError:
            raise CheckpointError(f"{self / self.CHECKPOINT}: no checkpoint") from None
        except Exception as exc:  # noqa: BLE001 - any unreadable file
            raise CheckpointError(f"{self / self.CHECKPOINT}: not a readable checkpoint ({exc})") from None

    def state(self, case: Case, t_end: float | None = None) -> Literal["new", "partial", "done"]:
        """Where the run of ``case`` to ``t_end`` [s] (default: the case's ``time.t_end``) stands in this folder:
        "new" (nothing to continue: start it), "partial" (a checkpoint before ``t_end``: resume it; an
        unreadable checkpoint counts here, the resume says why it cannot) or "done" (the checkpoint is at
        ``t_end`` or later). Raises CaseError for a folder of another case, FileNotFoundError for a folder
        that is not a run folder."""
        t_end = case.time.t_end if t_end is None else float(t_end)
        if self.is_empty():
            return "new"
        if not (self / self.CHECKPOINT).exists() and self.startable(case):
            return "new"
        self.check_case(case)
        try:
            return "done" if self.checkpoint_time() >= t_end - TIME_TOLERANCE else "partial"
        except CheckpointError:
            return "partial"

    def summary(self, required: bool = False) -> dict | None:
        """The folder's summary.json (the numbers of the run's last leg), or None when it has none (readable);
        ``required``: FileNotFoundError instead of None."""
        try:
            summary = json.loads((self / self.SUMMARY).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            summary = None
        if not isinstance(summary, dict) and required:
            raise FileNotFoundError(f"{self.path}: no readable {self.SUMMARY} (no leg of the run has ended yet)")
        return summary if isinstance(summary, dict) else None

    def finished_summary(self, t_now: float) -> dict | None:
        """The summary of a run that finished at the checkpoint's time ``t_now`` [s], or None."""
        summary = self.summary()
        done = summary is not None and summary.get("finished") is True
        return summary if done and abs(float(summary.get("time", -1.0)) - t_now) <= TIME_TOLERANCE else None

    def write_summary(self, summary: dict) -> None:
        """Write summary.json atomically."""
        tmp = self / f".{self.SUMMARY}.tmp"
        tmp.write_text(json.dumps(summary, indent=2), encoding="utf-8")
        os.replace(tmp, self / self.SUMMARY)

    # ----------------------------------------------------------------------------- the log and the lock
    def log(self, message: str) -> None:
        """Add a time-stamped line to log.txt (for people to read)."""
        with open(self / self.LOG, "a", encoding="utf-8") as f:
            f.write(f"{wallclock.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")

    def lock(self):
        """Hold an advisory lock on ``RUN/.lock`` until the returned file is closed (or the process dies);
        RunFolderBusy when another process holds it."""
        import fcntl

        f = open(self / self.LOCK, "a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            pid = f.read().strip() or "?"
            f.close()
            raise RunFolderBusy(f"{self.path}: another fluidbed process (pid {pid}) is working in this run folder") \
                from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        return f

    def working_pid(self) -> int | None:
        """The pid of another process working in the folder (holding ``RUN/.lock``), or None."""
        import fcntl

        try:
            f = open(self / self.LOCK)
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

    def claim(self, case: Case):
        """The lock of the folder for a new run of ``case``: the folder made, or found empty, or holding a start of
        ``case`` that stopped before its first checkpoint (cleared but for its log and its legs, which go on)."""
        busy = FileExistsError(f"{self.path}: the output folder exists and is not empty (use --resume to continue "
                               "a run)")
        if self.path.exists() and not self.startable(case):
            raise busy
        self.path.mkdir(parents=True, exist_ok=True)
        lock = self.lock()
        try:
            if not self.startable(case):  # another process started a run here meanwhile
                raise busy
            stale = [p for p in self.path.iterdir() if p.name not in (self.LOCK, self.LOG, self.LEGS)]
            if stale:
                self.log("starting again: the previous start stopped before its first checkpoint")
                for p in stale:
                    shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        except BaseException:
            lock.close()
            raise
        return lock

    # ----------------------------------------------------------------------------- legs and cost
    def begin_leg(self, kind: Literal["run", "resume", "branch"], t_start: float, device: str,
                  source: Path | None = None, changes: list[tuple[str, object, object]] = ()) -> Leg:
        """Add the line of a leg beginning at simulated time ``t_start`` [s] (``source`` and the changed keys
        (key, new, old) for a branch) to legs.jsonl; the caller holds the folder's lock."""
        record = {"kind": kind, "date": _now(), "end_date": None, "t_start": float(t_start), "t_end": None,
                  "wall_s": None, "bed_wall_s": 0.0, "dem_steps": None, "particles": None,
                  "particle_steps_per_s": None, "end": "running", "device": device,
                  "fluidbed_version": __version__}
        if kind == "branch":
            record.update(source=str(source), changes=[[k, old, new] for k, new, old in changes])
        path = self / self.LEGS
        with open(path, "ab") as f:
            offset = f.tell()
            f.write(_line(record))
        return Leg(path, offset, record)

    def legs(self) -> list[dict]:
        """The records of legs.jsonl, oldest first (a line torn by a kill reads as a leg still "running").
        RunFolderError for a folder whose run began before fluidbed kept these records."""
        path = self / self.LEGS
        if not path.exists():
            if (self / self.LOG).exists():  # a run logs only once its first leg is recorded
                raise RunFolderError(f"{self.path}: no {self.LEGS}: the run folder predates the cost records "
                                     f"(its {self.LOG} is for reading only); run the case again for its cost")
            if (self / self.CASE).exists():
                return []  # a start killed before its first leg began
            raise FileNotFoundError(f"{self.path}: no {self.LEGS}; this is not a fluidbed run folder")
        legs = []
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                record = json.loads(line)
            except ValueError:
                record = {"end": "running"}
            legs.append(record)
        if legs and legs[0].get("kind") not in ("run", "branch"):
            raise RunFolderError(f"{self.path}: {self.LEGS} begins with a {legs[0].get('kind')!r} leg: the legs "
                                 f"before it predate the cost records (see {self.LOG}); run the case again for "
                                 "its cost")
        return legs

    def branch_origin(self) -> tuple[Path, float, str] | None:
        """(source run folder, branch time [s], the changed keys as text) of a branch made by ``fluidbed run
        --from``; None for a run that is not a branch."""
        legs = self.legs()
        if not legs or legs[0].get("kind") != "branch":
            return None
        first = legs[0]
        changes = ", ".join(f"{k} {old!r} -> {new!r}" for k, old, new in first["changes"]) or "no keys changed"
        return Path(first["source"]), float(first["t_start"]), changes

    def cost(self) -> dict:
        """Wall time per simulated second of the run, from its legs.

        Each ended leg adds its wall time [s] and the simulated time it covered [s] (a part redone after a
        failure counts twice, as it cost twice). Making the bed is not in the wall time and is reported apart
        (``bed_wall_s``). Legs still "running" (a process at work, or one that was killed) are counted in
        ``open_legs``. Returns {"legs" (the ended records), "wall_s", "simulated_s", "bed_wall_s", "open_legs",
        "wall_per_simulated_s" (None before any simulated time)}.
        """
        records = self.legs()
        legs = [leg for leg in records if leg.get("end") != "running"]
        wall = sum(leg["wall_s"] for leg in legs)
        simulated = sum(leg["t_end"] - leg["t_start"] for leg in legs)
        return {"legs": legs, "wall_s": wall, "simulated_s": simulated,
                "bed_wall_s": sum(leg["bed_wall_s"] for leg in legs), "open_legs": len(records) - len(legs),
                "wall_per_simulated_s": wall / simulated if simulated > 0 else None}
