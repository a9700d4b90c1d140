"""Parameter sweeps: many variants of one base case, each run as one task on Dask distributed.

A sweep file (TOML) names a base case, the parameters to vary and what to collect::

    name = "small"                       # the default output folder ./small
    base = "tiny.toml"                   # a case file (relative to the sweep file) or an embedded case;
                                         # or an inline [base] table holding a whole case
    mode = "product"                     # full factorial ("product") or all lists zipped ("zip")
    zip = [["gas.u0", "similarity.K"]]   # (product mode) groups that vary together
    t_end = 0.05                         # simulated time of every case [s] (sets time.t_end)
    threads_per_case = 1                 # numba threads of a case (default: cores / workers)
    retries = 2                          # retries of a case whose task raised an unexpected error
    output = "runs/small"                # output folder (relative to the current directory)

    [set]                                # fixed changes to the base case (not part of the case ids)
    "output.checkpoint_minutes" = 0.5

    [parameters]                         # dotted case keys -> a list, or a range table
    "gas.u0" = [1.0, 1.5, 2.0]
    "similarity.K" = {start = 1, stop = 2, num = 3}      # or {start, stop, step}; log = true: geometric
    "gas.drag" = ["gidaspow", "di_felice"]
    "analysis.threshold" = [0.75, 0.8]   # options of analyze_run vary too (no new simulation)

    [analysis]                           # run fluidbed.analysis.analyze_run on each case
    height = 0.05                        # any keyword of analyze_run except run_dir, out_dir, movie
    min_diameter = 0.0

    [table]
    statistics = ["pressure_drop_Pa", "analysis.bed.mean_pressure_drop", "analysis.bubbles.frequency"]
    x = "gas.u0"                         # the plot's abscissa (default: the first numeric parameter)

Cases, rows and folders: the parameters that are case keys define the *cases* (one simulation
each, one Dask task each, one folder ``OUTPUT/<case id>/`` each); ``analysis.*`` parameters add
analysis variants of a case, written to ``OUTPUT/<case id>/analysis-<variant id>/`` (without
them: ``OUTPUT/<case id>/analysis/``). Each (case, variant) is one *row* of the results table
``OUTPUT/results.csv`` (plot: ``OUTPUT/results.png``; everything, errors included:
``OUTPUT/sweep.json``). Ids come from the parameter values alone, in the order of the sweep
file: ``gas.u0=1.5__similarity.K=2``.

The package, one concern a module:

* :mod:`fluidbed.sweep.schema` -- the sweep file as written: its keys, range tables, key names;
* :mod:`fluidbed.sweep.plan` -- the plan: the file expanded into cases and rows, their ids and folders;
* :mod:`fluidbed.sweep.execution` -- the execution on Dask: what runs where, what is already done,
  failures, resuming, progress;
* :mod:`fluidbed.sweep.table` -- the results: the statistics of a row, results.csv, results.png, sweep.json.

The command line is ``fluidbed sweep`` (:func:`fluidbed.cli.cmd_sweep`).
"""

from .execution import run_sweep
from .plan import Sweep, SweepCase, SweepRow, load_sweep, sweep_from_dict
from .schema import SweepError
from .table import SweepOutcome, collect_statistics

__all__ = [
    "SweepError",
    "Sweep",
    "SweepCase",
    "SweepRow",
    "SweepOutcome",
    "load_sweep",
    "sweep_from_dict",
    "run_sweep",
    "collect_statistics",
]
