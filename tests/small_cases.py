"""Case dictionaries and the example studies' drivers, shared by the tests."""

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "validation"


def example_study(name: str):
    """The driver ``examples/validation/NAME/run.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f"{name}_run", EXAMPLES / name / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def small_case_dict(**tables):
    """A small valid bed: 300 spheres of 4 mm in a 0.05 x 0.012 x 0.2 m slab with the gas on.

    Keyword arguments are tables whose keys update (or add to) the base case's.
    """
    data = {
        "name": "small",
        "domain": {"lx": 0.05, "ly": 0.012, "lz": 0.2},
        "particles": {"diameter": 4e-3, "density": 2500.0, "count": 300},
        "gas": {"u0": 2.0, "nx": 4, "nz": 16},
    }
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return data
