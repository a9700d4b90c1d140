"""Where the particles are computed: a device object, made once from the case (``[run] device``).

As HOOMD-blue's ``hoomd.device.CPU`` / ``GPU``: a :class:`Device` makes the particle side of a run --
the DEM system (:meth:`Device.dem_system_class`) and the particle side of the gas coupling
(:meth:`Device.particles`) -- so that the simulation, the bed filling and the benchmarks never test a
device name themselves, and the core modules never import :mod:`fluidbed.cuda`: only
:class:`CUDA` does, when it is made.

- :class:`CPU`: numba's parallel loops (:class:`fluidbed.dem.system.DEMSystem`,
  :class:`fluidbed.coupling.CpuParticles`);
- :class:`CUDA`: an NVIDIA GPU through numba.cuda (:class:`fluidbed.cuda.dem.CudaDEMSystem`,
  :class:`fluidbed.cuda.coupling.CudaParticles`); making one raises
  :class:`fluidbed.cuda.CudaUnavailable` with the reason where no GPU (or simulator) can run it.

The physics both run is written once (:mod:`fluidbed.dem.contact`, :mod:`fluidbed.dem.forces`,
:mod:`fluidbed.gas.particle_forces`, the cloud-in-cell weights): the devices differ in where the
arrays live and how the loops are launched.
"""

from __future__ import annotations

import numba

from .dem.system import DEMSystem
from .gas.grid import Grid2D

__all__ = ["Device", "CPU", "CUDA", "DEVICES", "make_device"]


class Device:
    """The interface: a name, a description of the hardware, the DEM engine and the coupling's particle side."""

    name: str = ""

    def describe(self) -> str:
        """Where the particles run, in words (for logs and benchmark records)."""
        raise NotImplementedError

    def dem_system_class(self) -> type[DEMSystem]:
        """The DEM engine: a class with :class:`fluidbed.dem.system.DEMSystem`'s constructor and interface."""
        raise NotImplementedError

    def particles(self, dem: DEMSystem, grid: Grid2D):
        """The particle side of the gas coupling of ``dem`` on ``grid`` (the interface of
        :class:`fluidbed.coupling.CpuParticles`)."""
        raise NotImplementedError


class CPU(Device):
    """numba's parallel loops on this machine's cores."""

    name = "cpu"

    def describe(self) -> str:
        return f"CPU, {numba.get_num_threads()} numba threads"

    def dem_system_class(self) -> type[DEMSystem]:
        return DEMSystem

    def particles(self, dem: DEMSystem, grid: Grid2D):
        from .coupling import CpuParticles

        return CpuParticles(dem, grid)


class CUDA(Device):
    """An NVIDIA GPU (numba.cuda), or numba's CUDA simulator with ``NUMBA_ENABLE_CUDASIM=1``.

    Raises :class:`fluidbed.cuda.CudaUnavailable` (bad input: exit 2 on the command line) when made
    where neither can run.
    """

    name = "cuda"

    def __init__(self):
        from .cuda import check_available

        self._where = check_available()

    def describe(self) -> str:
        return f"CUDA, {self._where}"

    def dem_system_class(self) -> type[DEMSystem]:
        from .cuda.dem import CudaDEMSystem

        return CudaDEMSystem

    def particles(self, dem: DEMSystem, grid: Grid2D):
        from .cuda.coupling import CudaParticles

        return CudaParticles(dem, grid)


DEVICES: dict[str, type[Device]] = {"cpu": CPU, "cuda": CUDA}
"""The devices by the names a case file and ``--device`` use."""


def make_device(name: str) -> Device:
    """The device of a case's ``[run] device`` (``"cpu"`` or ``"cuda"``)."""
    try:
        return DEVICES[name]()
    except KeyError:
        raise ValueError(f"device {name!r}: allowed one of {', '.join(map(repr, DEVICES))}") from None
