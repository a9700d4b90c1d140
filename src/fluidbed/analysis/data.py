"""Reading a run folder's ``frames.h5`` into plain NumPy arrays.

Layout (written by :mod:`fluidbed.io`; SI units)::

    /                       attrs: case_json (JSON of the resolved case), scaled_json (the scaled numbers)
    /grid/x_centres (nx)    attrs: dx, dz, depth, lx, lz
    /grid/z_centres (nz)
    /gas/time (nt), /gas/eps (nt, nx, nz), /gas/p (nt, nx, nz)   (of a 3-D gas (nt, nx, ny, nz): the
                            analysis reads its vertical slice at mid-depth, j = ny // 2)
    /particles/time (nf), /particles/pos (nf, N, 3), /particles/vel (nf, N, 3),
    /particles/diameter (N), /particles/id (N)
    /bed/time (nb), /bed/pressure_drop (nb) [Pa], /bed/height (nb) [m], /bed/distributor_load (nb) [Pa],
    /bed/plenum_pressure (nb) [Pa]

Missing groups (or datasets) become ``None``; analysis code checks for them.
Analysis reads files only, never the live simulation. A run that is still running can be read:
the file is opened as an SWMR reader (:func:`fluidbed.io.frames.open_frames`), each group is cut
to the rows all its series have, and :func:`load_run` adds a note saying how far the run had got.
A file that cannot be read raises :class:`fluidbed.io.frames.FrameReadError`, naming it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..io.frames import H5_ERRORS, FrameReadError, open_frames, series_rows

__all__ = [
    "RunData",
    "load_run",
    "case_value",
    "frames_path",
    "iter_gas_frames",
    "read_particle_frames",
    "particle_frame_count",
]

FRAMES_FILE = "frames.h5"
_READ_ERRORS = (*H5_ERRORS, KeyError, ValueError)  # what h5py raises reading a torn file


@dataclass
class RunData:
    """Everything the analysis needs from one run, as NumPy arrays (None when absent).

    Arrays follow the package conventions: ``eps[t, i, k]`` with i along x and
    k along z; ``pos[f, n, :] = (x, y, z)`` sorted by particle id.
    """

    run_dir: Path
    case: dict[str, Any] | None = None
    scaled: dict[str, Any] | None = None  # the similarity-scaled numbers (scaled_json: K, gas_density, ...)
    u0: float | None = None  # superficial gas velocity [m/s], from case_json gas.u0
    # grid
    x_c: np.ndarray | None = None
    y_c: np.ndarray | None = None  # of a 3-D gas only
    z_c: np.ndarray | None = None
    dx: float | None = None
    dz: float | None = None
    depth: float | None = None
    lx: float | None = None
    lz: float | None = None
    # gas
    gas_time: np.ndarray | None = None
    eps: np.ndarray | None = None
    p: np.ndarray | None = None
    # particles
    particle_time: np.ndarray | None = None
    pos: np.ndarray | None = None
    vel: np.ndarray | None = None
    diameter: np.ndarray | None = None
    particle_id: np.ndarray | None = None
    # bed signals
    bed_time: np.ndarray | None = None
    pressure_drop: np.ndarray | None = None
    bed_height: np.ndarray | None = None
    distributor_load: np.ndarray | None = None
    plenum_pressure: np.ndarray | None = None  # under a distributor plate [Pa]; NaN without one
    notes: list[str] = field(default_factory=list)

    @property
    def has_gas(self) -> bool:
        return self.eps is not None and self.gas_time is not None

    @property
    def has_particles(self) -> bool:
        return self.pos is not None and self.particle_time is not None

    @property
    def has_bed(self) -> bool:
        return self.bed_time is not None


def frames_path(run_dir: str | Path) -> Path:
    """Path of ``frames.h5`` for a run folder (or the file itself if given)."""
    p = Path(run_dir)
    return p if p.is_file() else p / FRAMES_FILE


def case_value(case: dict[str, Any] | None, dotted: str, default: Any = None) -> Any:
    """Look up ``"gas.u0"``-style dotted keys in a nested case dict."""
    node: Any = case
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    return node


def _read(group, name, sel=None, rows=None):
    """``group[name]`` (its first ``rows`` rows, then ``sel`` of them), None when absent."""
    if group is None or name not in group:
        return None
    ds = group[name]
    if ds.ndim == 0:
        return np.asarray(ds[()])
    data = ds[:rows] if sel is None else ds[sel]
    return np.asarray(data)


def _gas_rows(ds, rows, whole: bool = False):
    """Rows ``rows`` (a slice or increasing indices) of a gas series: of a 3-D gas (nt, nx, ny, nz) its
    vertical slice at mid-depth, j = ny // 2 (:data:`SLICE_NOTE`), unless ``whole``."""
    return np.asarray(ds[rows] if ds.ndim != 4 or whole else ds[rows, :, ds.shape[2] // 2, :])


SLICE_NOTE = ("a 3-D gas: the gas fields here are its vertical slice at mid-depth (cells j = ny // 2, "
              "one cell thick), on which the 2-D analysis works")


def _unreadable(run_dir, exc: Exception) -> FrameReadError:
    why = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc  # a KeyError's str() adds quotes
    return FrameReadError(f"{FRAMES_FILE} in {Path(run_dir)} is not readable ({why})")


def _attr(obj, name):
    if obj is None or name not in obj.attrs:
        return None
    v = obj.attrs[name]
    return float(v) if np.ndim(v) == 0 else np.asarray(v)


def load_run(
    run_dir: str | Path,
    *,
    gas: bool = True,
    particles: bool = True,
    particle_frames: slice | np.ndarray | list[int] | None = None,
    gas_frames: slice | np.ndarray | list[int] | None = None,
    velocities: bool = True,
) -> RunData:
    """Load ``frames.h5`` of a run folder into a :class:`RunData`.

    ``gas=False`` / ``particles=False`` skip the (large) field / particle arrays, ``velocities=False`` the
    particle velocities alone (positions wanted, half the memory);
    ``particle_frames`` / ``gas_frames`` select frames (a slice or increasing
    indices) so that long runs need not fit in memory at once. Raises FileNotFoundError
    without a frame file and :class:`FrameReadError` for one that cannot be read.
    """
    path = frames_path(run_dir)
    if not path.exists():
        raise FileNotFoundError(f"no {FRAMES_FILE} in {run_dir}")
    run = RunData(run_dir=path.parent)
    try:
        _load(path, run, gas, particles, particle_frames, gas_frames, velocities)
    except FrameReadError:
        raise
    except _READ_ERRORS as exc:
        raise _unreadable(run.run_dir, exc) from None
    from ..io.run_folder import RunFolder

    pid = RunFolder(run.run_dir).working_pid()
    if pid is not None:
        ends = [float(t[-1]) for t in (run.gas_time, run.bed_time) if t is not None and t.size]
        upto = f"up to t = {max(ends):.6g} s" if ends else "none yet"
        run.notes.append(f"the run is still running (pid {pid}): these are the frames it had written ({upto})")
    return run


def _load(path: Path, run: RunData, gas, particles, particle_frames, gas_frames, velocities) -> None:
    with open_frames(path) as f:
        for attr in ("case_json", "scaled_json"):
            raw = f.attrs.get(attr)
            if raw is not None:
                if isinstance(raw, bytes):
                    raw = raw.decode()
                try:
                    setattr(run, attr[:-5], json.loads(str(raw)))
                except json.JSONDecodeError:
                    run.notes.append(f"{attr} is not valid JSON; ignored")
        u0 = case_value(run.case, "gas.u0")
        run.u0 = float(u0) if u0 is not None else None

        g = f.get("grid")
        if g is not None:
            run.x_c = _read(g, "x_centres")
            run.y_c = _read(g, "y_centres")
            run.z_c = _read(g, "z_centres")
            run.dx, run.dz = _attr(g, "dx"), _attr(g, "dz")
            run.depth, run.lx, run.lz = _attr(g, "depth"), _attr(g, "lx"), _attr(g, "lz")
            if run.dx is None and run.x_c is not None and run.x_c.size > 1:
                run.dx = float(np.mean(np.diff(run.x_c)))
            if run.dz is None and run.z_c is not None and run.z_c.size > 1:
                run.dz = float(np.mean(np.diff(run.z_c)))
            if run.lx is None and run.x_c is not None and run.dx is not None:
                run.lx = float(run.x_c.size * run.dx)
            if run.lz is None and run.z_c is not None and run.dz is not None:
                run.lz = float(run.z_c.size * run.dz)

        gg = f.get("gas")
        if gg is not None:
            sel, rows = gas_frames, series_rows(gg)
            run.gas_time = _read(gg, "time", sel, rows)
            if gas:
                chosen = slice(rows) if sel is None else sel
                run.eps, run.p = (_gas_rows(gg[name], chosen) if name in gg else None for name in ("eps", "p"))
                if "eps" in gg and gg["eps"].ndim == 4:
                    run.notes.append(SLICE_NOTE)

        pg = f.get("particles")
        if pg is not None:
            sel, rows = particle_frames, series_rows(pg)
            run.particle_time = _read(pg, "time", sel, rows)
            run.diameter = _read(pg, "diameter")
            run.particle_id = _read(pg, "id")
            if particles:
                run.pos = _read(pg, "pos", sel, rows)
                if velocities:
                    run.vel = _read(pg, "vel", sel, rows)

        bg = f.get("bed")
        if bg is not None:
            rows = series_rows(bg)
            run.bed_time = _read(bg, "time", rows=rows)
            run.pressure_drop = _read(bg, "pressure_drop", rows=rows)
            run.bed_height = _read(bg, "height", rows=rows)
            run.distributor_load = _read(bg, "distributor_load", rows=rows)
            run.plenum_pressure = _read(bg, "plenum_pressure", rows=rows)


def particle_frame_count(run_dir: str | Path) -> tuple[int, int]:
    """(number of particle frames, number of particles) without loading them."""
    with open_frames(frames_path(run_dir)) as f:
        if "particles" not in f or "pos" not in f["particles"]:
            return 0, 0
        return series_rows(f["particles"]), int(f["particles"]["pos"].shape[1])


def iter_gas_frames(run_dir: str | Path, names=("eps",), chunk: int = 128, start: int = 0, stop: int | None = None,
                    whole: bool = False):
    """Yield ``(n, t_n, {name: field_n})`` for gas frames ``start`` <= n < ``stop`` (default: all there are),
    reading ``chunk`` frames at a time.

    Keeps memory bounded for long runs; ``names`` are datasets under ``/gas`` (eps, p); of a 3-D gas, their
    vertical slice at mid-depth (as :func:`load_run`), or with ``whole`` the 3-D fields.
    """
    try:
        yield from _gas_frames(run_dir, names, chunk, start, stop, whole)
    except FrameReadError:
        raise
    except _READ_ERRORS as exc:
        raise _unreadable(run_dir, exc) from None


def _gas_frames(run_dir, names, chunk, start, stop, whole):
    with open_frames(frames_path(run_dir)) as f:
        g = f["gas"]
        t = np.asarray(g["time"][:series_rows(g) if stop is None else min(stop, series_rows(g))])
        names = [nm for nm in names if nm in g]
        for a in range(start, t.size, chunk):
            b = min(t.size, a + chunk)
            block = {nm: _gas_rows(g[nm], slice(a, b), whole) for nm in names}
            for n in range(a, b):
                yield n, float(t[n]), {nm: block[nm][n - a] for nm in names}


def read_particle_frames(run_dir: str | Path, frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, pos, vel) of the particle frames with the given (sorted, unique) indices."""
    idx = np.unique(np.asarray(frames, dtype=int))
    try:
        with open_frames(frames_path(run_dir)) as f:
            g = f["particles"]
            t = np.asarray(g["time"][()])[idx]
            pos = np.asarray(g["pos"][idx]) if idx.size else np.zeros((0, 0, 3))
            vel = np.asarray(g["vel"][idx]) if "vel" in g and idx.size else np.zeros_like(pos)
    except FrameReadError:
        raise
    except _READ_ERRORS as exc:
        raise _unreadable(run_dir, exc) from None
    return t, pos, vel
