"""The results of a sweep: what is collected per row and the files that hold it.

Per row (a case and an analysis variant) the table holds ``case_id`` (the row's id), ``folder`` (the
case's run folder under the sweep's output), ``status`` ("done" or "failed"), every parameter, every
statistic of ``[table] statistics`` (:func:`collect_statistics`) and ``error`` (empty for a done
row). A statistic is ``summary.KEY`` (the run's summary.json), ``analysis.A.B`` (the analysis
summary), ``scale.KEY`` (scale.json) or a bare ``KEY`` (summary.json, else the analysis summary).
The files, in the sweep's output folder::

    results.csv   the table: one line per row, the columns in that order (a float as Python's repr,
                  true/false, a list or table as JSON, a missing value or a non-finite number empty)
    results.png   each numeric statistic against ``[table] x`` (default: the first numeric parameter
                  that varies), one line per combination of the other varying parameters
    sweep.json    everything: the sweep's parameters and statistics, its wall time, per case its
                  status, error, whether it was skipped, resumed or run, and the rows of the table

The execution (:mod:`fluidbed.sweep.execution`) hands :func:`write_results` one *outcome* per case:
``{"id", "status", "error", "rows": {row id: {"status", "error", "stats"}}}`` and what it knows of
the run (``skipped``, ``ran``, ``resumed``, ``pid``, ``wall_s``, ``notes``).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time as wallclock
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io.run_folder import RunFolder
from .plan import Sweep, fmt_value

__all__ = ["SweepOutcome", "collect_statistics", "write_results", "TABLE", "PLOT", "SUMMARY"]

TABLE, PLOT, SUMMARY = "results.csv", "results.png", "sweep.json"
"""The files of the results in the sweep's output folder."""


def read_json(path: Path) -> dict | None:
    """The JSON object in ``path``, or None when it is missing, unreadable or not an object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` to ``path`` as JSON, atomically."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str), encoding="utf-8")
    os.replace(tmp, path)


_MISSING = object()


def _lookup(doc: Any, parts: list[str]) -> Any:
    """The value at the dotted path ``parts`` in ``doc``, or _MISSING."""
    if not parts:
        return doc
    if not isinstance(doc, dict):
        return _MISSING
    for i in range(len(parts), 0, -1):  # keys may hold dots ("0.85")
        key = ".".join(parts[:i])
        if key in doc:
            found = _lookup(doc[key], parts[i:])
            if found is not _MISSING:
                return found
    return _MISSING


def collect_statistics(case_dir: str | Path, analysis_dir: str | Path | None, statistics: list[str]) -> dict:
    """The chosen statistics of one row, read from its folders (None where a value is missing)."""
    case_dir = Path(case_dir)
    folder = RunFolder(case_dir)
    summary = folder.summary() or {}
    scale_doc = read_json(folder / folder.SCALE) or {}
    analysis = read_json(Path(analysis_dir) / "summary.json") if analysis_dir is not None else None
    out = {}
    for name in statistics:
        if name.startswith("summary."):
            value = _lookup(summary, name.split(".")[1:])
        elif name.startswith("scale."):
            value = _lookup(scale_doc, name.split(".")[1:])
        elif name.startswith("analysis."):
            value = _lookup(analysis or {}, name.split(".")[1:])
        else:
            value = _lookup(summary, name.split("."))
            if value is _MISSING and analysis is not None:
                value = _lookup(analysis, name.split("."))
        out[name] = None if value is _MISSING else value
    return out


@dataclass
class SweepOutcome:
    """What a sweep did: one dict per row (case_id, folder, status, parameters, statistics, error)."""

    rows: list[dict]
    output: Path
    table: Path
    plot: Path | None
    summary: Path
    wall_s: float
    n_cases: int
    n_skipped: int
    n_ran: int

    @property
    def n_done(self) -> int:
        return sum(r["status"] == "done" for r in self.rows)

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "done" for r in self.rows)

    @property
    def exit_code(self) -> int:
        """The exit status of ``fluidbed sweep``: 0 every row done, 1 some row failed."""
        return 0 if self.n_failed == 0 else 1


def write_results(sweep: Sweep, outcomes: dict[str, dict], t0: float) -> SweepOutcome:
    """Write results.csv, results.png (``[table] plot``) and sweep.json of ``sweep`` from the ``outcomes`` of
    its cases (by case id); ``t0``: the sweep's start on :func:`time.monotonic`."""
    rows = _table_rows(sweep, outcomes)
    table = sweep.output / TABLE
    _write_table(table, sweep, rows)
    plot = None
    if sweep.plot:
        plot = _plot(sweep.output / PLOT, sweep, rows)
    wall = wallclock.monotonic() - t0
    n_skipped = sum(bool(o.get("skipped")) for o in outcomes.values())
    n_ran = sum(bool(o.get("ran")) for o in outcomes.values())
    summary_path = sweep.output / SUMMARY
    write_json(summary_path, {
        "name": sweep.name, "description": sweep.description, "output": str(sweep.output),
        "parameters": sweep.parameters, "statistics": sweep.statistics, "wall_time_s": wall,
        "cases": [{"id": sc.id, "params": sc.params, **{k: v for k, v in outcomes.get(sc.id, {}).items()
                                                        if k not in ("rows", "id")}} for sc in sweep.cases],
        "rows": rows,
    })
    return SweepOutcome(rows=rows, output=sweep.output, table=table, plot=plot, summary=summary_path, wall_s=wall,
                        n_cases=len(sweep.cases), n_skipped=n_skipped, n_ran=n_ran)


def _table_rows(sweep: Sweep, outcomes: dict[str, dict]) -> list[dict]:
    """The rows of the table, in the order of the plan."""
    rows = []
    for r in sweep.rows:
        o = outcomes.get(r.case_id, {"status": "failed", "error": "not run", "rows": {}})
        ro = o.get("rows", {}).get(r.id)
        status = ro["status"] if ro else "failed"
        error = (ro or {}).get("error") or (None if status == "done" else o.get("error"))
        stats = (ro or {}).get("stats") or {}
        rows.append({"case_id": r.id, "folder": r.case_id, "status": status, **r.params,
                     **{s: stats.get(s) for s in sweep.statistics}, "error": error})
    return rows


def _cell(v: Any) -> str:
    """A value as a cell of results.csv."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    if isinstance(v, (dict, list)):
        return json.dumps(v)
    return str(v)


def _write_table(path: Path, sweep: Sweep, rows: list[dict]) -> None:
    columns = ["case_id", "folder", "status", *sweep.parameters, *sweep.statistics, "error"]
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in columns])
    os.replace(tmp, path)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _plot(path: Path, sweep: Sweep, rows: list[dict]) -> Path | None:
    """Each numeric statistic against the x parameter, one line per combination of the others."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    stats = [s for s in sweep.statistics if any(_is_number(r.get(s)) for r in rows if r["status"] == "done")]
    if not stats:
        return None
    params = list(sweep.parameters)
    x = sweep.x
    if x is None:
        varying = [p for p in params if len(sweep.parameters[p]) > 1]
        numeric = [p for p in varying if all(_is_number(v) for v in sweep.parameters[p])]
        x = (numeric or varying or params or [None])[0]
    others = [p for p in params if p != x and len(sweep.parameters[p]) > 1]
    ncol = min(3, len(stats))
    nrow = -(-len(stats) // ncol)
    fig = Figure(figsize=(4.6 * ncol, 3.4 * nrow), layout="constrained")
    FigureCanvasAgg(fig)
    xs_all = sweep.parameters.get(x, [None]) if x else [None]
    categorical = not all(_is_number(v) for v in xs_all)
    for i, stat in enumerate(stats):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        groups: dict[tuple, list] = {}
        for r in rows:
            if r["status"] != "done" or not _is_number(r.get(stat)):
                continue
            key = tuple(r.get(p) for p in others)
            xv = r.get(x) if x else r["case_id"]
            groups.setdefault(key, []).append((xv, r[stat]))
        for key, pts in groups.items():
            if categorical:
                order = {v: j for j, v in enumerate(xs_all)}
                pts = sorted(pts, key=lambda p: order.get(p[0], 0))
                xv = [order.get(p[0], 0) for p in pts]
            else:
                pts = sorted(pts, key=lambda p: p[0])
                xv = [p[0] for p in pts]
            label = ", ".join(f"{p.split('.')[-1]}={fmt_value(v)}" for p, v in zip(others, key)) or None
            ax.plot(xv, [p[1] for p in pts], marker="o", label=label)
        if categorical:
            ax.set_xticks(range(len(xs_all)), [fmt_value(v) for v in xs_all], rotation=30)
        ax.set_xlabel(x or "case")
        ax.set_ylabel(stat)
        ax.grid(True, alpha=0.3)
        if others and i == 0:
            ax.legend(fontsize="small")
    fig.suptitle(f"sweep {sweep.name}")
    fig.savefig(path, dpi=110)
    return path
