"""The :class:`Simulation`: a scaled case made runnable, advanced by ``run(t_end)``, watched by reporters.

Reporters (HOOMD/OpenMM style) observe the run after every advance and never change it:
:class:`FrameReporter` writes ``frames.h5`` (and VTK files on request), :class:`CheckpointReporter`
writes the exact state every few wall-clock minutes and on SIGINT/SIGTERM,
:class:`ProgressReporter` shows simulated time, speed and an ETA.

The exact state (:meth:`Simulation.state_dict`) is every DEM array in its current row order
(positions, velocities, spins, forces, the pair list with its tangential-spring history, the
wall-contact history, the particle ids), the gas fields (u, w, p, eps), the coupling's pending
momentum correction and its cumulative balances, the simulated time and the step counters. The
run draws no random numbers: the only random generator is the seeded bed filling, whose result
is in the state, so no generator state is needed. A run resumed from a checkpoint is therefore
bit-for-bit the uninterrupted run when the numerical kernels give the same results for the
same inputs (one thread; with more, see the tests).

A run that goes unstable raises :class:`SimulationUnstable` saying what and where; the state is
checked before every checkpoint is written, so the checkpoint on disk is always a good one.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time as wallclock
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from . import __version__
from .bed import PackedBed, create_bed
from .coupling import GasCoupling
from .device import make_device
from .gas.grid import Grid2D
from .gas.solver import GasSolver, GasSolverDivergence
from .io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint
from .io.frames import FrameFile, FrameWriteError
from .similarity import ScaledCase, contact_parameters

__all__ = ["Simulation", "SimulationUnstable", "FrameReporter", "CheckpointReporter", "ProgressReporter",
           "resume_simulation", "OVERLAP_LIMIT", "CHECKPOINT_FORMAT"]

OVERLAP_LIMIT = 0.3
"""A contact overlapping by more than this fraction of the smaller diameter stops the run as unstable."""

CHECKPOINT_FORMAT = 1
"""Version of the checkpoint's layout (stored as ``checkpoint_format``)."""

DEM_CHUNK = 20
"""DEM steps per advance in a run without gas."""


class SimulationUnstable(RuntimeError):
    """The run went unstable; the message says what and where."""


class Simulation:
    """A CFD-DEM (or DEM-only) run of a scaled case.

    ``bed``: a packed bed to start from (default: create or load the cached one).
    """

    def __init__(self, scaled: ScaledCase, bed: PackedBed | None = None, use_cache: bool = True, progress=None):
        self.scaled = scaled
        case = scaled.case
        if bed is None:
            bed = create_bed(scaled, use_cache=use_cache, progress=progress)
        self.box = np.array([case.domain.lx, case.domain.ly, case.domain.lz])
        self.device = make_device(case.device)
        self.dem = self.device.dem_system_class()(self.box, bed.pos, bed.radius, case.particles.density,
                                                  contact=contact_parameters(scaled.case), dt=scaled.dt)
        self.grid = None
        self.coupling = None
        if case.gas.enabled:
            self.grid = Grid2D(case.gas.nx, case.gas.nz, case.domain.lx, case.domain.lz, case.domain.ly)
            solver = GasSolver(self.grid, scaled.gas_density, scaled.gas_viscosity, scaled.u0,
                               jets=[(j.x_min, j.x_max, j.velocity) for j in case.gas.jets],
                               side_walls=case.gas.side_walls.replace("-", "_"),
                               wall_friction=case.gas.wall_friction)
            self.coupling = GasCoupling(self.dem, self.grid, solver, case.gas.drag,
                                        scaled.drag_diameter / scaled.diameter, case.gas.eps_min,
                                        case.gas.coupling_interval, smoothing_length=case.gas.smoothing_length,
                                        particles=self.device.particles(self.dem, self.grid))
        self.time = 0.0
        self.n_advances = 0
        self.reporters: list = []
        self.wall_time = 0.0
        self.timing = {"checks": 0.0, "output": 0.0}  # wall-clock seconds of the checks and of the reporters
        self._stop_signal: int | None = None
        self._stop_reason: str | None = None
        self.failed = False  # set while reporters finish after an exception

    # ------------------------------------------------------------------ observables
    @property
    def in_gas_step(self) -> bool:
        """True when the last advance stopped inside a gas step (at the ``t_end`` of a run)."""
        return self.coupling is not None and self.coupling.in_gas_step

    @property
    def gas(self) -> GasSolver | None:
        return None if self.coupling is None else self.coupling.solver

    def pressure_drop(self) -> float:
        """Gas pressure at the distributor minus the outlet pressure [Pa] (NaN without gas)."""
        return float("nan") if self.gas is None else self.gas.pressure_drop()

    def bed_height(self) -> float:
        """Height below which 99 % of the particle tops lie [m]."""
        return float(np.quantile(self.dem.pos[:, 2] + self.dem.radius, 0.99))

    def distributor_load(self) -> float:
        """Normal contact force of the bottom wall (the distributor) on the particles per bed area [Pa]:
        the part of the bed's weight that the gas does not carry (its time mean; see
        :meth:`DEMSystem.wall_normal_load`). In a fluidized bed with frictionless walls, time-averaged,
        pressure drop (less the gas head) + distributor load = the buoyant weight per area."""
        return self.dem.wall_normal_load(4) / (self.box[0] * self.box[1])

    def particles_by_id(self) -> tuple[np.ndarray, np.ndarray]:
        return self.dem.by_id(self.dem.pos), self.dem.by_id(self.dem.vel)

    # ------------------------------------------------------------------ running
    def add_reporter(self, reporter) -> None:
        self.reporters.append(reporter)
        reporter.start(self)

    @property
    def stop_signal(self) -> int | None:
        """The signal (SIGINT, SIGTERM) that stopped the last :meth:`run`, or None."""
        return self._stop_signal

    @property
    def stop_reason(self) -> str | None:
        """Why a reporter stopped the run (:meth:`stop`), or None."""
        return self._stop_reason

    @property
    def stopping(self) -> bool:
        """A signal or a reporter has asked the run to stop."""
        return self._stop_signal is not None or self._stop_reason is not None

    def stop(self, reason: str) -> None:
        """Stop the run after the advance in progress, for a reporter that cannot do its work (a frame
        that cannot be written): the checkpoint reporter writes a checkpoint and :meth:`run` returns
        False. It stays set: a later :meth:`run` returns at once."""
        if self._stop_reason is None:
            self._stop_reason = reason

    def advance(self, t_end: float = math.inf) -> None:
        """One gas step with its DEM sub-steps (or DEM_CHUNK DEM steps without gas), or the rest of the gas
        step in progress; it stops at the first DEM step at or after ``t_end`` [s] when that comes first
        (the gas step is then in progress: :attr:`in_gas_step`). Stopping inside a gas step and going on
        gives the same trajectory as not stopping."""
        t0 = wallclock.perf_counter()
        steps_left = max(1, math.ceil((t_end - self.dem.time) / self.dem.dt - 1e-9)) if t_end < math.inf else None
        if self.coupling is None:
            self.dem.step(DEM_CHUNK if steps_left is None else min(DEM_CHUNK, steps_left))
        else:
            try:
                self.coupling.advance(max_steps=steps_left)
            except GasSolverDivergence as exc:
                raise SimulationUnstable(f"t = {self.dem.time:.6g} s: the gas solve diverged: {exc}") from None
            except (ValueError, ArithmeticError) as exc:  # a state the gas step cannot take: a failed run
                raise SimulationUnstable(f"t = {self.dem.time:.6g} s: the gas step failed: {exc}") from None
        self.time = self.dem.time
        self.n_advances += not self.in_gas_step  # gas steps (or DEM chunks) completed
        t1 = wallclock.perf_counter()
        self.check(overlap=self.n_advances % 10 == 0)
        self.timing["checks"] += wallclock.perf_counter() - t1
        self.wall_time += wallclock.perf_counter() - t0

    def check(self, overlap: bool = True) -> None:
        """Raise :class:`SimulationUnstable` for a non-finite particle or gas state, a particle outside
        the domain or (``overlap``) a contact overlapping by more than OVERLAP_LIMIT of its diameter."""
        dem = self.dem
        bad = dem.invalid_particle()
        if bad is not None:
            i, what = bad
            if what == "non-finite":
                raise SimulationUnstable(f"t = {self.time:.6g} s: particle {dem.ids[i]} has a non-finite position or velocity")
            raise SimulationUnstable(
                f"t = {self.time:.6g} s: particle {dem.ids[i]} left the domain at {np.round(dem.pos[i], 6).tolist()} m")
        if self.gas is not None:
            for name in ("u", "w", "p", "eps"):
                a = getattr(self.gas, name)
                if not np.all(np.isfinite(a)):
                    cell = np.unravel_index(int(np.argmin(np.isfinite(a))), a.shape)
                    raise SimulationUnstable(f"t = {self.time:.6g} s: the gas {name} is not finite at cell "
                                             f"(i, k) = {tuple(int(c) for c in cell)}")
        if overlap and dem.n > 1:
            if dem.max_overlap() > OVERLAP_LIMIT:
                i, j, frac = dem.worst_overlap()
                where = np.round(0.5 * (dem.pos[i] + dem.pos[j]), 6).tolist()
                raise SimulationUnstable(
                    f"t = {self.time:.6g} s: particles {dem.ids[i]} and {dem.ids[j]} overlap by {100 * frac:.1f} % "
                    f"of the diameter at {where} m (limit {100 * OVERLAP_LIMIT:.0f} %): "
                    "the time step is too large or the spring too soft for the load")

    def _on_signal(self, signum, frame):
        self._stop_signal = signum

    def run(self, t_end: float) -> bool:
        """Advance to simulated time ``t_end`` [s]; returns False if stopped early by SIGINT/SIGTERM
        or by a reporter (:meth:`stop`).

        The run ends at the first DEM step at or after ``t_end``, whatever the gas step: the last
        advance stops inside its gas step if need be (:attr:`in_gas_step`), and so does an advance at
        a time a reporter asks for (``next_report_time``, the frame reporter's next frame). A gas step
        in progress is part of the state, so a run continued from there, to this ``t_end`` or a later
        one, is bit for bit the run that never stopped.

        A signal only sets a flag: the advance in progress completes, the reporters see it
        (the checkpoint reporter writes a checkpoint) and run returns. After an exception the
        reporters finish with ``sim.failed`` set (no checkpoint of the failed state is written)
        and the exception propagates.
        """
        handlers = {}
        self._stop_signal = None
        self.failed = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                handlers[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread
                pass
        # the parallel loops are numba's: BLAS threads (the gas's banded Cholesky) would only wait
        # spinning between their calls and slow numba's threads down (measured 1.7x at K = 32)
        blas = threadpool_limits(1, user_api="blas")
        try:
            while self.time < t_end - 1e-12 and not self.stopping:
                # OpenMM-like: a reporter that needs the state at a given time says when
                self.advance(min([t_end] + [r.next_report_time(self) for r in self.reporters
                                            if hasattr(r, "next_report_time")]))
                t0 = wallclock.perf_counter()
                for r in self.reporters:
                    r.update(self)
                self.timing["output"] += wallclock.perf_counter() - t0
        except BaseException:
            self.failed = True
            for r in self.reporters:
                try:
                    r.finish(self)
                except Exception:  # noqa: BLE001 - the first error is the one to report
                    pass
            raise
        finally:
            blas.restore_original_limits()
            for sig, h in handlers.items():
                signal.signal(sig, h)
        for r in self.reporters:
            r.finish(self)
        return not self.stopping

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """The exact state (see the module docstring): a flat mapping of names to arrays and scalars."""
        state = {f"dem_{k}": v for k, v in self.dem.state_dict().items()}
        if self.coupling is not None:
            state.update({f"cpl_{k}": v for k, v in self.coupling.state_dict().items()})
        state.update(time=self.time, n_advances=self.n_advances)
        return state

    def load_state_dict(self, state: dict, regrid: bool = False) -> None:
        """Restore a :meth:`state_dict`; ``regrid``: the gas state may be of another grid over the same
        domain (it is interpolated onto this one: :meth:`GasCoupling.load_state_dict`)."""
        n = np.shape(state["dem_pos"])[0]
        if n != self.dem.n:
            raise ValueError(f"the checkpoint holds {n} particles, this simulation {self.dem.n}")
        if ("cpl_gas_u" in state) != (self.coupling is not None):
            raise ValueError("the checkpoint and this simulation differ in whether the gas is solved")
        self.dem.load_state_dict({k[4:]: v for k, v in state.items() if k.startswith("dem_")})
        if self.coupling is not None:
            self.coupling.load_state_dict({k[4:]: v for k, v in state.items() if k.startswith("cpl_")}, regrid)
        self.time = float(state["time"])
        self.n_advances = int(state["n_advances"])


FRAME_RETRY_DELAYS = (0.1, 1.0, 5.0)
"""Wall-clock seconds waited before each new try of a frame write that failed [s]; after the last try
the frame reporter stops the run, which then writes a checkpoint (:meth:`Simulation.stop`)."""


class FrameReporter:
    """Writes gas frames every ``frame_interval``, particle frames every ``particle_interval`` (at the first
    DEM step at or after each multiple: the run stops there), the bed series after every gas step and
    frame; with ``vtk`` (a :class:`fluidbed.io.vtk.VTKWriter`) each frame as VTK too.

    ``frames.h5`` stays open in SWMR mode while the run writes it, so that it can be read meanwhile
    (:mod:`fluidbed.io.frames`). A write that fails is tried again after each of
    :data:`FRAME_RETRY_DELAYS`; if it still fails, the run is stopped (:meth:`Simulation.stop`) and
    its checkpoint keeps what could not be written: the rows of the bed series not yet in the file,
    and the frame schedule, so that the continued run writes the missed frame first.
    """

    def __init__(self, path: Path, frame_interval: float, particle_interval: float, vtk=None):
        self.file = FrameFile(path)
        self.frame_interval = frame_interval
        self.particle_interval = particle_interval
        self.vtk = vtk
        self.rows: dict[str, int] = {}  # rows written to each group, what a checkpoint records
        self.next_gas = self.next_particles = -math.inf
        self._bed: list[tuple[float, float, float, float]] = []
        self._resumed: dict | None = None

    def resume_from(self, state: dict) -> None:
        """Take the frame schedule and the unwritten bed rows stored in a checkpoint (called before start)."""
        self._resumed = {k: float(state[k]) for k in ("frames_next_gas", "frames_next_particles") if k in state}
        self._bed = [tuple(float(v) for v in row) for row in state.get("frames_bed_pending", ())]

    def start(self, sim: Simulation) -> None:
        try:
            self._retry(lambda: self._start(sim))
        except FrameWriteError as exc:
            sim.stop(str(exc))

    def _start(self, sim: Simulation) -> None:
        if self._resumed is None or not self.file.path.exists():
            attrs = {"case_json": sim.scaled.case.model_dump_json(),
                     "scaled_json": json.dumps({k: v for k, v in vars(sim.scaled).items() if k != "case"}),
                     "fluidbed_version": __version__}
            self.file.create(attrs, grid=sim.grid, diameter=sim.dem.by_id(2.0 * sim.dem.radius))
            self.rows = dict.fromkeys(("particles", "bed") if sim.grid is None else ("gas", "particles", "bed"), 0)
            if self.vtk is not None:
                self.vtk.start(sim, resume=False)
            self.next_gas = self.next_particles = -math.inf
            self._write(sim, force=True)
            return
        self.file.add_series("bed", "distributor_load")  # frames written before fluidbed recorded it
        self.rows = self.file.counts()
        self.next_gas = self._resumed.get("frames_next_gas", self.rows.get("gas", 0) * self.frame_interval)
        self.next_particles = self._resumed.get("frames_next_particles",
                                                self.rows.get("particles", 0) * self.particle_interval)
        if self.vtk is not None:
            self.vtk.start(sim, resume=True, gas_times=self.file.times("gas"),
                           particle_times=self.file.times("particles"))
        if sim.time >= min(self.next_gas, self.next_particles) - 1e-12:  # a frame a failed write missed
            self._write(sim)

    @staticmethod
    def _retry(write) -> None:
        for delay in FRAME_RETRY_DELAYS:
            try:
                write()
                return
            except FrameWriteError:
                wallclock.sleep(delay)
        write()

    def _append(self, group: str, **values) -> int:
        """Write ``values`` after the rows ``group`` has; returns the index of the first."""
        first = self.rows[group]
        self.file.write(group, first, **values)
        self.rows[group] = first + int(np.size(values["time"]))
        return first

    def _flush_bed(self) -> None:
        if self._bed:
            t, dp, h, load = zip(*self._bed)
            self._append("bed", time=t, pressure_drop=dp, height=h, distributor_load=load)
            self._bed.clear()

    def _write(self, sim: Simulation, force: bool = False) -> None:
        self._flush_bed()
        if force or sim.time >= self.next_gas - 1e-12:
            if sim.gas is not None:
                g = sim.gas
                k = self._append("gas", time=sim.time, eps=g.eps, p=g.p, u=g.u, w=g.w)
                if self.vtk is not None:
                    self.vtk.write_gas(k, sim.time, sim.grid, g.eps, g.p, g.u, g.w)
            self.next_gas = (math.floor(sim.time / self.frame_interval + 1e-9) + 1) * self.frame_interval
        if force or sim.time >= self.next_particles - 1e-12:
            pos, vel = sim.particles_by_id()
            k = self._append("particles", time=sim.time, pos=pos, vel=vel)
            if self.vtk is not None:
                self.vtk.write_particles(k, sim.time, pos, vel, sim.dem.by_id(2.0 * sim.dem.radius))
            self.next_particles = (math.floor(sim.time / self.particle_interval + 1e-9) + 1) * self.particle_interval

    def next_report_time(self, sim: Simulation) -> float:
        """The time of the next frame [s]: the run stops there (inside a gas step if need be)."""
        return min(self.next_gas, self.next_particles)

    def update(self, sim: Simulation) -> None:
        due = sim.time >= min(self.next_gas, self.next_particles) - 1e-12
        if sim.in_gas_step and not due:  # a stop inside a gas step (the run's t_end): no row, as if not stopped
            return
        self._bed.append((sim.time, sim.pressure_drop(), sim.bed_height(), sim.distributor_load()))
        if due:
            try:
                self._retry(lambda: self._write(sim))
            except FrameWriteError as exc:
                sim.stop(f"{exc}, tried {len(FRAME_RETRY_DELAYS) + 1} times")

    def state(self) -> dict:
        """What a checkpoint needs to continue the frames exactly: the rows written, the schedule and the
        bed rows that could not be written yet."""
        was_open = self.file.is_open
        try:
            self._flush_bed()  # so that the rows match the state
        except FrameWriteError:
            pass  # they go into the checkpoint instead
        finally:
            if not was_open:  # after finish: leave the file closed
                self.file.close()
        state = {f"frames_{g}": n for g, n in self.rows.items()}
        state.update(frames_next_gas=self.next_gas, frames_next_particles=self.next_particles)
        if self._bed:
            state["frames_bed_pending"] = np.array(self._bed)
        return state

    def finish(self, sim: Simulation) -> None:
        try:
            self._retry(self._flush_bed)
        except FrameWriteError as exc:
            if not sim.failed:
                sim.stop(f"{exc}, tried {len(FRAME_RETRY_DELAYS) + 1} times")
        finally:
            self.file.close()


class CheckpointReporter:
    """Writes ``checkpoint.npz`` at the start of a new run, every ``minutes`` of wall-clock time, on a stop
    and at the end (for a run ending in a short advance: before it, see :meth:`Simulation.run`); never a
    state that fails :meth:`Simulation.check`, and nothing after an exception."""

    def __init__(self, path: Path, minutes: float, frames: FrameReporter | None = None):
        self.path = Path(path)
        self.interval = 60.0 * minutes
        self.frames = frames
        self.written_at: float | None = None  # simulated time of the last checkpoint written
        self.count = 0

    def start(self, sim: Simulation) -> None:
        self.last = wallclock.monotonic()
        if not self.path.exists():
            self.write(sim)  # a new run: the state after the filling, so that a killed run can resume

    def write(self, sim: Simulation) -> None:
        sim.check(overlap=True)  # never replace a good checkpoint by a bad state
        state = sim.state_dict()
        if self.frames is not None:
            state.update(self.frames.state())
        state.update(checkpoint_format=CHECKPOINT_FORMAT, fluidbed_version=__version__,
                     wall_time=sim.wall_time)
        write_checkpoint(self.path, state)
        self.last = wallclock.monotonic()
        self.written_at = sim.time
        self.count += 1

    def update(self, sim: Simulation) -> None:
        if wallclock.monotonic() - self.last >= self.interval or sim.stopping:
            self.write(sim)

    def finish(self, sim: Simulation) -> None:
        if not sim.failed and self.written_at != sim.time:
            self.write(sim)


def resume_simulation(sim: Simulation, checkpoint: Path, frames: "FrameFile | FrameReporter | None") -> dict:
    """Restore ``sim`` from a checkpoint and cut the frame file back to the frames it had then (made one a run
    can write first: :meth:`FrameFile.make_appendable`); returns the state."""
    state = read_checkpoint(checkpoint)
    fmt = int(state.get("checkpoint_format", 1))
    if fmt > CHECKPOINT_FORMAT:
        raise CheckpointError(f"{checkpoint}: written in checkpoint format {fmt} by fluidbed "
                              f"{state.get('fluidbed_version')}, newer than this fluidbed reads ({CHECKPOINT_FORMAT})")
    try:
        sim.load_state_dict(state)
    except (KeyError, ValueError) as exc:
        raise CheckpointError(f"{checkpoint}: does not match this run's case ({exc})") from None
    sim.wall_time = float(state.get("wall_time", 0.0))
    reporter = frames if isinstance(frames, FrameReporter) else None
    file = reporter.file if reporter is not None else frames
    if file is not None and file.path.exists():
        file.make_appendable()
        file.truncate({k[7:]: int(v) for k, v in state.items()
                       if k.startswith("frames_") and k[7:] in ("gas", "particles", "bed")})
    if reporter is not None:
        reporter.resume_from(state)
    return state


class StepProgress:
    """A callable ``progress(done, total, stage="")`` for the bed settling: a rich bar on a terminal, plain
    lines otherwise; ``stage`` says what the steps of this bar are (each stage gets its own bar)."""

    def __init__(self, label: str, stream=None, every_seconds: float = 10.0):
        self.label = label
        self.stream = stream or sys.stderr
        self.every = every_seconds
        self.last = -math.inf
        self._bar = None

    def __call__(self, done: int, total: int, stage: str = "") -> None:
        label = f"{self.label}: {stage}" if stage else self.label
        if _is_terminal(self.stream):
            if self._bar is None:
                from rich.console import Console
                from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
                self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                     TimeRemainingColumn(), console=Console(file=self.stream), transient=True)
                self._bar.start()
                self._task = self._bar.add_task(label, total=total)
            self._bar.update(self._task, completed=done)
            if done >= total:
                self._bar.stop()
                self._bar = None
            return
        now = wallclock.monotonic()
        if now - self.last >= self.every or done >= total:
            print(f"[fluidbed] {label}: step {done:,} / {total:,}", file=self.stream, flush=True)
            self.last = now


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class ProgressReporter:
    """Simulated time, steps per second and ETA: a rich bar on a terminal, plain log lines otherwise
    (one at the start, then every ``every_seconds`` of wall-clock time, and one at the end)."""

    def __init__(self, t_end: float, stream=None, every_seconds: float = 10.0):
        self.t_end = t_end
        self.stream = stream or sys.stderr
        self.every = every_seconds
        self._bar = None

    def start(self, sim: Simulation) -> None:
        self.t0 = wallclock.monotonic()
        self.sim_t0 = sim.time
        self.steps0 = sim.dem.n_steps
        self.last = self.t0
        if _is_terminal(self.stream):
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                 TextColumn("t = {task.completed:.3f} / {task.total:.3f} s"),
                                 TextColumn("{task.fields[rate]}"), TimeRemainingColumn(),
                                 console=Console(file=self.stream))
            self._bar.start()
            self._task = self._bar.add_task(sim.scaled.case.name, total=self.t_end, completed=sim.time, rate="")
        else:
            self._line(sim, "start")

    def _rate(self, sim) -> tuple[float, float]:
        elapsed = max(wallclock.monotonic() - self.t0, 1e-9)
        steps_per_s = (sim.dem.n_steps - self.steps0) / elapsed
        sim_rate = (sim.time - self.sim_t0) / elapsed
        eta = max(self.t_end - sim.time, 0.0) / sim_rate if sim_rate > 0 else float("inf")
        return steps_per_s, eta

    def _line(self, sim, what: str = "") -> None:
        steps_per_s, eta = self._rate(sim)
        eta_text = "ETA --" if not math.isfinite(eta) else f"ETA {_duration(eta)}"
        print(f"[fluidbed] {sim.scaled.case.name}: t = {sim.time:.4f} / {self.t_end:.4f} s, "
              f"{steps_per_s:,.0f} steps/s, {eta_text}" + (f" ({what})" if what else ""),
              file=self.stream, flush=True)

    def update(self, sim: Simulation) -> None:
        now = wallclock.monotonic()
        if self._bar is not None:
            steps_per_s, _ = self._rate(sim)
            self._bar.update(self._task, completed=sim.time, rate=f"{steps_per_s:,.0f} steps/s")
        elif now - self.last >= self.every:
            self._line(sim)
            self.last = now

    def finish(self, sim: Simulation) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        else:
            self._line(sim, "failed" if sim.failed else "stopped" if sim.stopping else "done")


def _duration(seconds: float) -> str:
    """12 s, 3 min 20 s, 2 h 05 min."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {(seconds % 3600) // 60:02d} min"
