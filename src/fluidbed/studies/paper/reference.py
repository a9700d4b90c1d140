"""The paper's numbers (Liu et al.: the pseudo-2-D bed, Tables 1-3) and the paper study's fixed settings.

Only the paper study and the studies that set their results beside the paper's (the similarity study's
"Table 2 of fluidbed") read these; the library knows nothing of the paper. Units: SI.
"""

from __future__ import annotations

import math
from typing import Sequence

from ...case import Case, case_from_dict
from ...cost import extrapolate_cost

__all__ = [
    "CASE_NAME",
    "PAPER_COUNT",
    "PAPER_LOADS",
    "PAPER_KS",
    "PAPER_TABLE3",
    "TABLE3_QUANTITIES",
    "HEIGHT",
    "MIN_DIAMETER",
    "TOLERANCE",
    "T_START",
    "THRESHOLDS",
    "VELOCITY_WINDOW",
    "TRACER_DT",
    "SENSITIVITY_SETTLE",
    "paper_case",
    "paper_table",
    "paper_reference",
]

# ---------------------------------------------------------------------------- the paper
CASE_NAME = "paper_pseudo2d"
"""The embedded case of the paper's bed (``src/fluidbed/cases/paper_pseudo2d.toml``, the paper's Table 1)."""

PAPER_COUNT = 1_228_800_000
"""Nominal real particle count of the paper's bed (Table 2, K = 1)."""

PAPER_LOADS = {1: 1.0, 4: 1.0 / 388.0, 16: 1.0 / 150_000.0}
"""The paper's measured load ratios (Table 2)."""

PAPER_KS = (1, 4, 8, 16, 32)
"""The scale factors of the paper's Table 2."""

PAPER_TABLE3 = {
    "mean_diameter": {"experiment": 0.163, "K=4": 0.152, "K=16": 0.148},
    "mean_rise_velocity": {"experiment": 1.09, "K=4": 1.15, "K=16": 1.24},
    "frequency": {"experiment": 2.5, "K=4": 2.62, "K=16": 2.75},
    "consistency_ratio": {"experiment": 0.2},
}
"""The paper's Table 3: bubbles crossing 0.8 m with D_b >= 0.13 m, the experiment and its simulations at
K = 4 and 16 (and the experiment's consistency number f_b (pi D_b^2/4) / (U0 - U_mf))."""

TABLE3_QUANTITIES = (
    ("mean_diameter", "mean bubble diameter", "m"),
    ("mean_rise_velocity", "mean rise velocity", "m/s"),
    ("frequency", "bubble frequency", "1/(s m)"),
)
"""The rows of Table 3: (key, label, unit)."""

HEIGHT = 0.8
"""Measuring height of the paper's bubble statistics [m]."""

MIN_DIAMETER = 0.13
"""The paper's size filter on bubbles crossing the measuring height [m]."""

# ---------------------------------------------------------------------------- the study's settings
TOLERANCE = 0.15
"""Acceptance: a Table 3 quantity within this fraction of the experiment."""

T_START = 5.0
"""Default start-up transient left out of the analysis [s]."""

THRESHOLDS = (0.8, 0.85)
"""Void fractions of a bubble: the paper's and a second one to show the sensitivity."""

VELOCITY_WINDOW = 2
"""Gas frames on each side of a crossing that a bubble's rise velocity is fitted over (the analysis default;
1 is the paper's single-step centroid method)."""

TRACER_DT = 6.0
"""Flow pattern (paper Fig. 5): tracers marked at T0 and shown at T0 + this [s]."""

SENSITIVITY_SETTLE = 2.0
"""A sensitivity run (a branch of the validation run) is analysed from this long after its branch point [s]."""


def paper_case(count: int = PAPER_COUNT) -> Case:
    """The paper's bed (Table 1) as a case: 1 x 0.037 x 2 m, glass 0.29 mm / 2610 kg/m^3, air, nominal count."""
    return case_from_dict({
        "name": "paper_bed",
        "domain": {"lx": 1.0, "ly": 0.037, "lz": 2.0},
        "particles": {"diameter": 0.29e-3, "density": 2610.0, "count": count},
        "gas": {"u0": 0.322, "density": 1.205, "viscosity": 1.8e-5, "nx": 100, "nz": 200},
        "similarity": {"count_mode": "nominal"},
    })


def paper_table(particle_steps_per_s: float, step_cost: tuple[float, float] | None = None,
                Ks: Sequence[int] = PAPER_KS) -> list[dict]:
    """Table 2 of fluidbed: the paper's bed at each K, nominal count 1 228 800 000 / K^3 and its loads.

    The DEM step is that of :func:`fluidbed.similarity.scale` (t_c / 20 of the virtual particle).
    Loads [wall seconds per simulated second] are extrapolated by :func:`fluidbed.cost.extrapolate_cost`:
    "constant" at a fixed cost per particle-step (``particle_steps_per_s``), "overhead" (when
    ``step_cost`` = (a, b) is given) at a + b N seconds per step. Ratios are to K = 1 of the same model;
    the paper's measured ratio (``paper_ratio``) is given where it has one, and the ideal K^-4.5 always.
    """
    rows = []
    for row in extrapolate_cost(paper_case(), Ks, particle_steps_per_s, step_cost):
        items = list(row.items())
        at = [k for k, _ in items].index("ideal_ratio") + 1
        rows.append(dict(items[:at] + [("paper_ratio", PAPER_LOADS.get(row["K"]))] + items[at:]))
    return rows


def paper_reference(case_name: str | None, height: float, min_diameter: float) -> dict | None:
    """The paper's Table 3 for :func:`fluidbed.analysis.report.analyze_run`'s ``reference``: for the
    paper's case (``CASE_NAME``) analysed at the paper's height and size filter, else None."""
    if case_name != CASE_NAME or not (math.isclose(height, HEIGHT) and math.isclose(min_diameter, MIN_DIAMETER)):
        return None
    return {"columns": {"experiment": "exp.", "K=4": "paper K=4", "K=16": "paper K=16"}, "values": PAPER_TABLE3}
