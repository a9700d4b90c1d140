"""The device object: made once from the case, it makes the DEM engine and the coupling's particle side;
the core never imports the CUDA backend on the CPU."""

import json
import os
import subprocess
import sys

import pytest

from fluidbed.coupling import CpuParticles
from fluidbed.cuda import CudaUnavailable
from fluidbed.dem.system import DEMSystem
from fluidbed.device import CPU, CUDA, DEVICES, make_device


def test_the_cpu_device_makes_the_numba_engine_and_particle_side():
    device = make_device("cpu")
    assert isinstance(device, CPU) and device.name == "cpu" and "numba threads" in device.describe()
    assert device.dem_system_class() is DEMSystem
    assert set(DEVICES) == {"cpu", "cuda"} and DEVICES["cuda"] is CUDA


def test_an_unknown_device_names_the_allowed_ones():
    with pytest.raises(ValueError, match="device 'gpu': allowed one of 'cpu', 'cuda'"):
        make_device("gpu")


def test_a_cuda_device_where_none_can_run_says_why(monkeypatch):
    import fluidbed.cuda as backend

    monkeypatch.setattr(backend, "simulator_enabled", lambda: False)
    monkeypatch.setattr(backend, "gpu_count", lambda: 0)
    with pytest.raises(CudaUnavailable, match="device 'cuda': no NVIDIA GPU"):
        make_device("cuda")
    monkeypatch.setattr(backend, "simulator_enabled", lambda: True)
    assert make_device("cuda").describe() == "CUDA, numba CUDA simulator (NUMBA_ENABLE_CUDASIM=1: correct but slow, " \
                                             "for testing)"


def test_a_cpu_run_uses_the_devices_pieces_and_never_imports_the_cuda_backend(tmp_path):
    """A whole CPU run in a fresh process: the simulation's device, its DEM engine and coupling particle side
    are the CPU's, and no module of fluidbed.cuda was imported."""
    code = f"""
import json, sys
from pathlib import Path
from fluidbed.case import case_from_dict
from fluidbed.runner import run_case
from fluidbed.simulation import Simulation
from fluidbed.similarity import scale
data = {{"name": "small", "domain": {{"lx": 0.05, "ly": 0.012, "lz": 0.2}},
        "particles": {{"diameter": 4e-3, "density": 2500.0, "count": 60}},
        "gas": {{"u0": 2.0, "nx": 4, "nz": 16}}, "time": {{"t_end": 0.01, "settle_time": 0.01}}}}
case = case_from_dict(data)
sim = Simulation(scale(case), use_cache=False)
sim.run(0.005)
run_case(case, Path({str(tmp_path / "run")!r}), progress=False, figures=False)
print(json.dumps({{"device": type(sim.device).__name__, "dem": type(sim.dem).__name__,
                  "particles": type(sim.coupling.particles).__name__,
                  "cuda": sorted(m for m in sys.modules if m.startswith("fluidbed.cuda"))}}))
"""
    env = {**os.environ, "FLUIDBED_CACHE": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert result == {"device": "CPU", "dem": DEMSystem.__name__, "particles": CpuParticles.__name__, "cuda": []}
