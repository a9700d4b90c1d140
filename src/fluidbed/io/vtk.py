"""VTK output for ParaView (``[output] vtk = true``), written with pyevtk.

Layout of ``RUN/vtk/`` (SI units)::

    particles_000000.vtu ...   the particles as points: velocity (vector), diameter, id
    particles.pvd              their time series (open this in ParaView)
    gas_000000.vts ...         the gas grid as a structured grid (nx x 1 x nz cells over the slab
                               depth; nx x ny x nz of a 3-D gas): eps, p and the gas velocity at the
                               cell centres (vector)
    gas.pvd                    its time series

File number k is frame k of the same group in ``frames.h5``. Every file, the ``.pvd`` indexes
included, is written under a temporary name and renamed into place, so a killed run never
leaves a half-written file under a final name; a resumed run rewrites the indexes from the
frames it kept and removes the files of the frames it cut.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["VTKWriter"]


def _pyevtk():
    try:
        from pyevtk.hl import gridToVTK, pointsToVTK
        from pyevtk.vtk import VtkGroup
    except ImportError:  # pragma: no cover - pyevtk is a dependency
        raise ImportError("VTK output needs the package pyevtk: pip install pyevtk") from None
    return gridToVTK, pointsToVTK, VtkGroup


class VTKWriter:
    """Writes particle and gas frames as VTK files into ``folder`` with ``.pvd`` time series."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.series: dict[str, list[tuple[float, str]]] = {"particles": [], "gas": []}

    def start(self, sim, resume: bool = False, gas_times=(), particle_times=()) -> None:
        """Prepare the folder; on resume, keep the files of the frames kept and remove the rest."""
        self.folder.mkdir(parents=True, exist_ok=True)
        if not resume:
            for old in self.folder.glob("*"):
                if old.suffix in (".vtu", ".vts", ".pvd"):
                    old.unlink()
            return
        for group, ext, times in (("particles", "vtu", particle_times), ("gas", "vts", gas_times)):
            self.series[group] = []
            for k, t in enumerate(np.asarray(times, dtype=float)):
                name = self._name(group, k, ext)
                if (self.folder / name).exists():
                    self.series[group].append((float(t), name))
            for old in self.folder.glob(f"{group}_*.{ext}"):
                try:
                    index = int(old.stem.split("_")[-1])
                except ValueError:
                    continue
                if index >= len(times):
                    old.unlink()
            if self.series[group]:
                self._write_pvd(group)

    @staticmethod
    def _name(group: str, k: int, ext: str) -> str:
        return f"{group}_{k:06d}.{ext}"

    def _tmp(self, name: str) -> str:
        return str(self.folder / f".tmp-{os.getpid()}-{name.rsplit('.', 1)[0]}")

    def _place(self, written: str, name: str) -> None:
        os.replace(written, self.folder / name)

    def write_particles(self, k: int, time: float, pos: np.ndarray, vel: np.ndarray, diameter: np.ndarray) -> Path:
        """Frame ``k``: the particles (rows in id order) as points with velocity, diameter and id."""
        _, points_to_vtk, _ = _pyevtk()
        name = self._name("particles", k, "vtu")
        col = [np.ascontiguousarray(pos[:, a], dtype=np.float64) for a in range(3)]
        v = tuple(np.ascontiguousarray(vel[:, a], dtype=np.float64) for a in range(3))
        data = {"velocity": v, "diameter": np.ascontiguousarray(diameter, dtype=np.float64),
                "id": np.arange(pos.shape[0], dtype=np.int64)}
        written = points_to_vtk(self._tmp(name), *col, data=data)
        self._place(written, name)
        self._add("particles", k, time, name)
        return self.folder / name

    def write_gas(self, k: int, time: float, grid, eps, p, velocities) -> Path:
        """Frame ``k``: the gas as a structured grid with eps, p and the cell-centre velocity: nx x 1 x nz cells
        over the slab of a 2-D gas (``velocities`` = (u, w)), nx x ny x nz of a 3-D one ((u, v, w))."""
        grid_to_vtk, _, _ = _pyevtk()
        name = self._name("gas", k, "vts")
        if len(grid.shape) == 3:
            xn, yn, zn = np.meshgrid(*(grid.faces(a) for a in range(3)), indexing="ij")
            cells = grid.shape
            centre = [np.moveaxis(0.5 * (np.moveaxis(q, a, 0)[:-1] + np.moveaxis(q, a, 0)[1:]), 0, a)
                      for a, q in enumerate(velocities)]
        else:
            xn, yn, zn = np.meshgrid(grid.x_faces, np.array([0.0, grid.depth]), grid.z_faces, indexing="ij")
            cells = (grid.nx, 1, grid.nz)
            u, w = velocities
            centre = [(0.5 * (u[:-1] + u[1:])).reshape(cells), np.zeros(cells),
                      (0.5 * (w[:, :-1] + w[:, 1:])).reshape(cells)]
        data = {"eps": np.array(eps, dtype=np.float64).reshape(cells), "p": np.array(p, dtype=np.float64).reshape(cells),
                "velocity": tuple(np.ascontiguousarray(c) for c in centre)}
        written = grid_to_vtk(self._tmp(name), np.ascontiguousarray(xn), np.ascontiguousarray(yn),
                              np.ascontiguousarray(zn), cellData=data)
        self._place(written, name)
        self._add("gas", k, time, name)
        return self.folder / name

    def _add(self, group: str, k: int, time: float, name: str) -> None:
        series = [(t, n) for t, n in self.series[group] if n != name]
        series.append((float(time), name))
        self.series[group] = series
        self._write_pvd(group)

    def _write_pvd(self, group: str) -> None:
        _, _, vtk_group = _pyevtk()
        tmp = self._tmp(f"{group}.pvd")
        index = vtk_group(tmp)
        for t, name in self.series[group]:
            index.addFile(filepath=str(self.folder / name), sim_time=t)
        index.save()
        os.replace(tmp + ".pvd", self.folder / f"{group}.pvd")
