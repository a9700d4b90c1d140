"""The suite runs in two pytest-xdist workers that share the tests and take over each other's when one runs
out (``-n 2 --dist worksteal`` in pyproject.toml: a module fixture, such as a settled bed, is built once in
each worker that runs a test of its file; measured in BENCHMARKS.md). Two workers share the
machine's cores, so each runs numba's parallel loops on one thread; a test that wants more threads sets
them itself and gets the worker's one thread back after it. The commands that tests start as
subprocesses keep numba's default threads (NUMBA_NUM_THREADS may not change in a process whose threads
have started), with OpenMP's threads waiting passively so that they do not spin against the other
worker. Without xdist (``-n 0``) the numba threads are left as they are."""

import os

import numba
import pytest

if os.environ.get("PYTEST_XDIST_WORKER") is not None:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # read when the OpenMP runtime starts, later
    numba.set_num_threads(1)


@pytest.fixture(autouse=True)
def _numba_threads_restored():
    threads = numba.get_num_threads()
    yield
    numba.set_num_threads(threads)
