"""The CUDA backend: the DEM and the particle side of the coupling on an NVIDIA GPU (numba.cuda).

``device = "cuda"`` on a run (``[run] device`` in a case, ``--device cuda`` on the command
line) keeps the particle state on the GPU between steps; the gas solve stays on the CPU
(a 2-D grid of a few thousand cells: see BENCHMARKS.md) and only grid fields cross the bus
at each gas step. Particles are copied back for output, checks and checkpoints only.

The physics is written once. The kernels here call the very functions the CPU loops call
(:func:`fluidbed.dem.contact.contact_force`, :func:`fluidbed.dem.forces.pair_contact`,
:func:`fluidbed.dem.forces.wall_contacts`, the integrator, the cloud-in-cell weights and the
drag laws), compiled for the GPU from their Python source by :func:`device_function`. Why
numba.cuda rather than Warp: the CPU kernels are already numba, so the same source compiles
for both targets without a second language or a translation layer, and numba's CUDA
simulator runs the GPU path on any machine (the tests do, in CI).

This module imports nothing from CUDA itself: :func:`gpu_count` asks the driver through
ctypes, so the package works, and says why ``cuda`` is unavailable, without a GPU or the
optional dependency (``pip install fluidbed[cuda]``).
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["CudaUnavailable", "gpu_count", "simulator_enabled", "check_available"]


class CudaUnavailable(ValueError):
    """``device = "cuda"`` was asked for where no GPU (or no numba CUDA target) can run it (bad input: exit 2)."""


def simulator_enabled() -> bool:
    """True when numba's CUDA simulator is on (``NUMBA_ENABLE_CUDASIM=1``): kernels run as Python threads."""
    from numba.core import config

    return bool(config.ENABLE_CUDASIM) or os.environ.get("NUMBA_ENABLE_CUDASIM", "0") not in ("", "0")


def gpu_count() -> int:
    """Number of CUDA devices the NVIDIA driver reports (0 without a driver), without importing numba.cuda."""
    for name in ("libcuda.so.1", "libcuda.so", "nvcuda.dll"):
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        count = ctypes.c_int(0)
        if lib.cuInit(0) != 0 or lib.cuDeviceGetCount(ctypes.byref(count)) != 0:
            return 0
        return int(count.value)
    return 0


def check_available() -> str:
    """Raise :class:`CudaUnavailable` with the reason when the CUDA backend cannot run; else say where it runs."""
    if simulator_enabled():
        return "numba CUDA simulator (NUMBA_ENABLE_CUDASIM=1: correct but slow, for testing)"
    n = gpu_count()
    if n == 0:
        raise CudaUnavailable("device 'cuda': no NVIDIA GPU found (the CUDA driver libcuda is missing or reports "
                              "no device); use device 'cpu', or set NUMBA_ENABLE_CUDASIM=1 to run the GPU kernels "
                              "in numba's simulator")
    try:
        from numba import cuda
    except ImportError as exc:  # pragma: no cover - numba always ships numba.cuda or numba-cuda
        raise CudaUnavailable(f"device 'cuda': numba.cuda cannot be imported ({exc}); "
                              "install the extra: pip install 'fluidbed[cuda]'") from None
    if not cuda.is_available():
        raise CudaUnavailable(f"device 'cuda': the driver reports {n} GPU(s) but numba cannot use them "
                              "(install the CUDA target: pip install 'fluidbed[cuda]')")
    name = cuda.get_current_device().name
    return f"{name.decode() if isinstance(name, bytes) else name} ({n} GPU(s))"
