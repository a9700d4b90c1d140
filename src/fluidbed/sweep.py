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

Statistics: ``summary.KEY`` (the run's summary.json), ``analysis.A.B`` (the analysis summary),
``scale.KEY`` (scale.json) or a bare ``KEY`` (summary.json, else the analysis summary).

Resilience: a case whose folder holds its run at t_end (and finished analyses with the same
options) is not submitted again; one whose run is not there yet continues it (the same case and
how far its run is: :meth:`fluidbed.io.run_folder.RunFolder.state`, the runner's rule; a folder
of another case is reported with the keys that differ); a task that dies with its worker is
rescheduled by Dask and resumes from the case's checkpoint; a case whose own input is bad
(validation, a bed that does not fit, an unstable run) is reported with its error and the other
cases go on.
The output folder must be visible to the workers under the same path (one machine, or a
shared file system).
"""

from __future__ import annotations

import csv
import hashlib
import inspect
import itertools
import json
import math
import os
import re
import shutil
import sys
import threading
import time as wallclock
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .case import Case, CaseError, case_from_dict, editable, embedded_cases, load_embedded, read_toml, set_key
from .io.run_folder import RunFolder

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
    "sweep_command",
    "add_sweep_arguments",
]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
TOPIC = "fluidbed-sweep"
"""Dask event topic on which the case tasks announce that they started."""

ANALYSIS_RECORD = "sweep_analysis.json"
"""Written into an analysis folder after the analysis finished: the options it ran with."""

MAX_ROWS = 100_000
_RANGE_KEYS = {"start", "stop", "step", "num", "log"}
_EXCLUDED_ANALYSIS = {"run_dir", "out_dir", "movie"}
_NAME = r"^[A-Za-z0-9_.\-]+$"


class SweepError(ValueError):
    """A sweep file that cannot be used; the message names the key and what is wrong."""


# ---------------------------------------------------------------------------------------------- schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True, strict=True, allow_inf_nan=False)


class Range(_Strict):
    """``{start, stop, step}`` (stop included when it falls on the grid) or ``{start, stop, num}``."""

    start: int | float
    stop: int | float
    step: int | float | None = None
    num: int | None = Field(None, ge=1, le=MAX_ROWS)
    log: bool = Field(False, description="num values evenly spaced in log (start, stop > 0)")

    @model_validator(mode="after")
    def _check(self) -> "Range":
        if (self.step is None) == (self.num is None):
            raise ValueError("give exactly one of 'step' and 'num'")
        if self.step is not None:
            if self.log:
                raise ValueError("'log' needs 'num', not 'step'")
            if self.step == 0 or (self.stop - self.start) * self.step < 0:
                raise ValueError(f"step {self.step} does not lead from {self.start} to {self.stop}")
            if (self.stop - self.start) / self.step + 1 > MAX_ROWS:
                raise ValueError(f"more than {MAX_ROWS} values")
        if self.log and (self.start <= 0 or self.stop <= 0):
            raise ValueError("'log' needs start > 0 and stop > 0")
        return self

    def values(self) -> list:
        if self.num is not None:
            n = self.num
            if n == 1:
                return [self.start]
            if self.log:
                a, b = math.log(self.start), math.log(self.stop)
                return [_round(math.exp(a + (b - a) * i / (n - 1))) for i in range(n)]
            return [_round(self.start + (self.stop - self.start) * i / (n - 1)) for i in range(n)]
        n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
        if all(isinstance(v, int) for v in (self.start, self.stop, self.step)):
            return [self.start + i * self.step for i in range(n)]
        return [_round(self.start + i * self.step) for i in range(n)]


class TableOptions(_Strict):
    statistics: list[str] = Field(default_factory=list, description="statistics collected per row")
    x: str | None = Field(None, description="parameter on the plot's abscissa")
    plot: bool = True


class SweepFile(_Strict):
    """The sweep file as written."""

    name: str = Field("sweep", min_length=1, max_length=100, pattern=_NAME)
    description: str = ""
    base: str | dict[str, Any]
    output: str | None = None
    mode: Literal["product", "zip"] = "product"
    zip: list[list[str]] = Field(default_factory=list)
    t_end: float | None = Field(None, gt=0.0)
    retries: int = Field(2, ge=0, le=100)
    figures: bool = Field(False, description="figures of each run and analysis")
    bed_cache: bool = Field(True, description="take packed beds from the bed cache")
    threads_per_case: int | None = Field(None, ge=1, le=1024, description=(
        "numba threads of each case (default: the worker's; a LocalCluster gives each worker cores / workers)"))
    overrides: dict[str, Any] = Field(default_factory=dict, alias="set")
    parameters: dict[str, Any] = Field(default_factory=dict)
    analysis: dict[str, Any] | None = None
    table: TableOptions = TableOptions()


# ---------------------------------------------------------------------------------------------- plan
@dataclass
class SweepRow:
    """One row of the results table: a case and an analysis variant."""

    id: str
    case_id: str
    params: dict[str, Any]
    analysis_id: str | None
    analysis_options: dict[str, Any] | None


@dataclass
class SweepCase:
    """One simulation: one Dask task, one folder."""

    id: str
    params: dict[str, Any]
    case: Case | None
    error: str | None
    rows: list[SweepRow] = field(default_factory=list)


@dataclass
class Sweep:
    """A checked sweep: the base case and every case and row it expands into."""

    name: str
    description: str
    base: Case
    parameters: dict[str, list]
    cases: list[SweepCase]
    rows: list[SweepRow]
    analysis: bool
    statistics: list[str]
    x: str | None
    plot: bool
    retries: int
    figures: bool
    bed_cache: bool
    threads_per_case: int | None
    output: Path
    source: Path | None = None

    @property
    def case_params(self) -> list[str]:
        return [k for k in self.parameters if not k.startswith("analysis.")]


def _round(v: float) -> float:
    return float(f"{v:.12g}")


def _one_line(exc: BaseException | str) -> str:
    text = str(exc).strip() or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def _analysis_options() -> list[str]:
    from .analysis.report import analyze_run

    return [p for p in inspect.signature(analyze_run).parameters if p not in _EXCLUDED_ANALYSIS]


def _is_range(value: Any) -> bool:
    return isinstance(value, dict) and bool(value) and set(value) <= _RANGE_KEYS and "start" in value


def _flatten(table: dict[str, Any], where: str, prefix: str = "", ranges: bool = True) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (ranges and _is_range(v)):
            if not v:
                raise SweepError(f"{where}.{key}: an empty table")
            out.update(_flatten(v, where, key + ".", ranges))
        else:
            if key in out:
                raise SweepError(f"{where}.{key}: given twice")
            out[key] = v
    return out


def _check_case_key(key: str, where: str) -> None:
    """Raise SweepError unless ``key`` (dotted) names a value of the case schema."""
    model: Any = Case
    parts = key.split(".")
    import difflib

    for i, part in enumerate(parts):
        fields = model.model_fields
        so_far = ".".join(parts[:i])
        if part not in fields:
            near = [f for f in fields if f.lower() == part.lower()] or \
                difflib.get_close_matches(part, list(fields), n=1, cutoff=0.5)
            full = f"{so_far}.{near[0]}" if (near and so_far) else (near[0] if near else None)
            if not so_far:
                near_top = difflib.get_close_matches(key, ["analysis"] + list(fields), n=1)
                if near_top and near_top[0] == "analysis":
                    full = "analysis.<option>"
            hint = f"; did you mean '{full}'?" if full else ""
            raise SweepError(f"{where}: '{key}' is not a case key{hint} "
                             f"(keys of {so_far or 'a case'}: {', '.join(fields)})")
        ann = fields[part].annotation
        sub = None
        for c in (ann, *getattr(ann, "__args__", ())):
            if isinstance(c, type) and issubclass(c, BaseModel):
                sub = c
        last = i == len(parts) - 1
        if last:
            if sub is not None and getattr(ann, "__origin__", None) is not list:
                raise SweepError(f"{where}: '{key}' is a table; name one of its keys "
                                 f"({', '.join(sub.model_fields)})")
            return
        if sub is None or getattr(ann, "__origin__", None) is list:
            raise SweepError(f"{where}: '{'.'.join(parts[:i + 1])}' is a value, not a table")
        model = sub


def _check_key(key: str, where: str, options: list[str] | None) -> None:
    if key.startswith("analysis."):
        opts = options if options is not None else _analysis_options()
        name = key[len("analysis."):]
        if name not in opts:
            import difflib

            near = difflib.get_close_matches(name, opts, n=1)
            hint = f"; did you mean 'analysis.{near[0]}'?" if near else ""
            raise SweepError(f"{where}: '{key}' is not an analysis option{hint} (options: {', '.join(opts)})")
        return
    _check_case_key(key, where)


def _set_case_key(data: dict, key: str, value: Any, where: str) -> None:
    """Set a dotted case key (:func:`fluidbed.case.set_key`: gas.u0_over_umf replaces gas.u0, and so on)."""
    try:
        set_key(data, key, value)
    except CaseError as exc:
        raise SweepError(f"{where}: {exc}") from None


def _fmt(value: Any) -> str:
    """A parameter value as it appears in ids and folder names."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return format(value, ".10g")
    if isinstance(value, str):
        return re.sub(r"[^A-Za-z0-9._+\-]", "_", value) or "_"
    text = json.dumps(value, sort_keys=True)
    return "h" + hashlib.sha1(text.encode()).hexdigest()[:8]


def _make_id(params: dict[str, Any]) -> str:
    text = "__".join(f"{k}={_fmt(v)}" for k, v in params.items())
    if len(text) > 150:
        text = text[:100] + "__" + hashlib.sha1(text.encode()).hexdigest()[:10]
    return text


def _values(key: str, spec: Any) -> list:
    where = f"parameters.{key}"
    if isinstance(spec, dict):
        try:
            values = Range.model_validate(spec).values()
        except ValidationError as exc:
            msgs = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'range'}: {e['msg'].removeprefix('Value error, ')}"
                             for e in exc.errors())
            raise SweepError(f"{where}: not a range table {{start, stop, step | num}} ({msgs})") from None
    elif isinstance(spec, list):
        values = list(spec)
    else:
        raise SweepError(f"{where}: give a list of values or a range table {{start, stop, step | num}} "
                         f"(got {spec!r}); a fixed value belongs in [set]")
    if not values:
        raise SweepError(f"{where}: no values")
    seen: dict[str, Any] = {}
    for v in values:
        f = _fmt(v)
        if f in seen and seen[f] != v:
            raise SweepError(f"{where}: the values {seen[f]!r} and {v!r} are the same in a case id ('{f}')")
        seen[f] = v
    return values


def _load_base(base: str | dict, base_dir: Path) -> dict:
    if isinstance(base, dict):
        return json.loads(json.dumps(base))
    path = Path(base)
    if not path.is_absolute():
        path = base_dir / path
    if base in embedded_cases() and not path.is_file():  # a folder named like an embedded case hides nothing
        return json.loads(load_embedded(base).model_dump_json(exclude_none=True))
    if path.suffix == ".toml" or path.exists():
        try:
            return read_toml(path, "base case file", SweepError)
        except SweepError as exc:
            raise SweepError(f"base: {exc}") from None
    raise SweepError(f"base: '{base}' is neither a case file nor an embedded case "
                     f"(embedded: {', '.join(embedded_cases())})")


def _validation_message(exc: ValidationError) -> str:
    lines = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "sweep"
        if e["type"] == "extra_forbidden":
            import difflib

            valid = [f.alias or n for n, f in SweepFile.model_fields.items()] if len(e["loc"]) == 1 else \
                list(TableOptions.model_fields) if e["loc"][0] == "table" else []
            near = difflib.get_close_matches(str(e["loc"][-1]), valid, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            lines.append(f"{loc}: unknown key{hint} (valid keys: {', '.join(valid)})")
        elif e["type"] == "missing":
            lines.append(f"{loc}: required key is missing")
        else:
            lines.append(f"{loc}: {e['msg'].removeprefix('Value error, ')} (got {e.get('input')!r})")
    return "\n".join(dict.fromkeys(lines))


def sweep_from_dict(data: dict[str, Any], base_dir: str | Path = ".", output: str | Path | None = None,
                    source: Path | None = None) -> Sweep:
    """Check a parsed sweep file and expand it into cases and rows; raises :class:`SweepError`.

    ``base_dir``: the folder a relative ``base`` is taken from (the sweep file's folder).
    ``output``: overrides the file's ``output`` (default ``./<name>``).
    """
    if not isinstance(data, dict):
        raise SweepError("sweep: the document must be a TOML table")
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_validation_message(exc)) from None
    options = _analysis_options()

    # the base case, with [set] and t_end
    base_data = editable(_load_base(spec.base, Path(base_dir)))
    overrides = _flatten(spec.overrides, "set", ranges=False)
    for key, value in overrides.items():
        if key.startswith("analysis."):
            raise SweepError(f"set.{key}: analysis options belong in [analysis]")
        _check_case_key(key, f"set.{key}")
        _set_case_key(base_data, key, value, f"set.{key}")
    if spec.t_end is not None:
        _set_case_key(base_data, "time.t_end", spec.t_end, "t_end")
    try:
        base = case_from_dict(base_data)
    except CaseError as exc:
        raise SweepError("base case: " + "; ".join(str(exc).splitlines())) from None

    # analysis options
    analysis_table = dict(spec.analysis) if spec.analysis is not None else None
    enabled = analysis_table is not None and bool(analysis_table.pop("enabled", True))
    if analysis_table:
        for key in analysis_table:
            _check_key(f"analysis.{key}", f"analysis.{key}", options)

    # parameters
    flat = _flatten(spec.parameters, "parameters")
    params: dict[str, list] = {}
    for key, value in flat.items():
        _check_key(key, f"parameters.{key}", options)
        if key in overrides:
            raise SweepError(f"parameters.{key}: also fixed in [set]")
        params[key] = _values(key, value)
    analysis_params = [k for k in params if k.startswith("analysis.")]
    if analysis_params and not enabled:
        raise SweepError(f"parameters.{analysis_params[0]}: analysis parameters need the analysis "
                         "([analysis] table without enabled = false)")

    # axes: zipped groups and single parameters, in the order of first appearance
    names = list(params)
    if spec.mode == "zip":
        if spec.zip:
            raise SweepError("zip: groups are for mode = \"product\"; mode = \"zip\" zips every parameter")
        groups = [names] if names else []
    else:
        grouped: dict[str, int] = {}
        for gi, group in enumerate(spec.zip):
            if len(group) < 2:
                raise SweepError(f"zip: the group {group} needs at least two parameters")
            for name in group:
                if name not in params:
                    raise SweepError(f"zip: '{name}' is not one of the parameters ({', '.join(names)})")
                if name in grouped:
                    raise SweepError(f"zip: '{name}' is in two groups")
                grouped[name] = gi
        groups, placed = [], set()
        for name in names:
            if name in placed:
                continue
            group = spec.zip[grouped[name]] if name in grouped else [name]
            groups.append(list(group))
            placed.update(group)
    axes = []
    for group in groups:
        lengths = {n: len(params[n]) for n in group}
        if len(set(lengths.values())) > 1:
            raise SweepError("zip: zipped parameters need lists of one length ("
                             + ", ".join(f"{n} has {k}" for n, k in lengths.items()) + ")")
        axes.append([dict(zip(group, combo)) for combo in zip(*(params[n] for n in group))])
    n_rows = math.prod(len(a) for a in axes) if axes else 1
    if n_rows > MAX_ROWS:
        raise SweepError(f"parameters: {n_rows} rows, more than {MAX_ROWS}")

    # rows and cases
    base_dump = json.loads(base.model_dump_json(exclude_none=True))
    base_options = {"figures": spec.figures, "movie": False, **(analysis_table or {})}
    cases: dict[str, SweepCase] = {}
    rows: list[SweepRow] = []
    for combo in itertools.product(*axes) if axes else [()]:
        merged: dict[str, Any] = {}
        for part in combo:
            merged.update(part)
        row_params = {n: merged[n] for n in names}
        case_params = {k: v for k, v in row_params.items() if not k.startswith("analysis.")}
        a_params = {k: v for k, v in row_params.items() if k.startswith("analysis.")}
        case_id = _make_id(case_params) or "base"
        if case_id not in cases:
            data = editable(json.loads(json.dumps(base_dump)))
            for k, v in case_params.items():
                _set_case_key(data, k, v, f"parameters.{k}")
            case, error = None, None
            try:
                case = case_from_dict(data)
                from .checks import preflight

                preflight(case)  # the scaled numbers, the time step, the fit of the bed: before any worker
            except ValueError as exc:
                case, error = None, _one_line(exc)
            cases[case_id] = SweepCase(case_id, case_params, case, error)
        analysis_id = _make_id(a_params) if a_params else None
        row_id = case_id if analysis_id is None else f"{case_id}__{analysis_id}"
        opts = None
        if enabled:
            opts = dict(base_options)
            opts.update({k[len("analysis."):]: v for k, v in a_params.items()})
        row = SweepRow(row_id, case_id, row_params, analysis_id, opts)
        cases[case_id].rows.append(row)
        rows.append(row)
    ids = [r.id for r in rows]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise SweepError(f"parameters: two rows have the id '{dup}' (repeated values?)")

    # statistics
    stats = list(spec.table.statistics)
    if not stats:
        stats = ["pressure_drop_Pa", "bed_height_m", "wall_time_s"]
        if enabled:
            stats += ["analysis.bed.mean_pressure_drop", "analysis.bed.mean_bed_height",
                      "analysis.bed.dominant_frequency"]
    for s in stats:
        if not s.strip():
            raise SweepError("table.statistics: an empty name")
        if s.startswith("analysis.") and not enabled:
            raise SweepError(f"table.statistics: '{s}' needs the analysis ([analysis] table)")
    if len(set(stats)) != len(stats):
        raise SweepError("table.statistics: a statistic is named twice")
    x = spec.table.x
    if x is not None and x not in params:
        raise SweepError(f"table.x: '{x}' is not one of the parameters ({', '.join(names) or 'none'})")

    out = Path(output if output is not None else (spec.output or spec.name))
    return Sweep(name=spec.name, description=spec.description, base=base, parameters=params,
                 cases=list(cases.values()), rows=rows, analysis=enabled, statistics=stats, x=x,
                 plot=spec.table.plot, retries=spec.retries, figures=spec.figures,
                 bed_cache=spec.bed_cache, threads_per_case=spec.threads_per_case, output=out.absolute(),
                 source=source)


def load_sweep(path: str | Path, output: str | Path | None = None) -> Sweep:
    """Load, check and expand a sweep file; raises :class:`SweepError`."""
    path = Path(path)
    data = read_toml(path, "sweep file", SweepError)
    try:
        return sweep_from_dict(data, base_dir=path.parent, output=output, source=path.absolute())
    except SweepError as exc:
        raise SweepError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------------------------------- folders
def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str), encoding="utf-8")
    os.replace(tmp, path)


def _analysis_dir(outdir: Path, row: SweepRow | dict) -> Path:
    aid = row.analysis_id if isinstance(row, SweepRow) else row["analysis_id"]
    return outdir / ("analysis" if aid is None else f"analysis-{aid}")


def _norm(obj: Any) -> Any:
    return json.loads(json.dumps(obj, sort_keys=True, default=str))


def _analysis_done(adir: Path, options: dict) -> bool:
    record = _read_json(adir / ANALYSIS_RECORD)
    return (record is not None and _norm(record.get("options")) == _norm(options)
            and (adir / "summary.json").exists())


_MISSING = object()


def _lookup(doc: Any, parts: list[str]) -> Any:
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
    scale_doc = _read_json(folder / folder.SCALE) or {}
    analysis = _read_json(Path(analysis_dir) / "summary.json") if analysis_dir is not None else None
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


# ---------------------------------------------------------------------------------------------- the task
def _emit(token: str, kind: str, **info) -> None:
    try:
        from distributed import get_worker

        worker = get_worker()
        prefix = f"fluidbed-sweep-{token}-"
        executing = [str(ts.key)[len(prefix):] for ts in worker.state.executing if str(ts.key).startswith(prefix)]
        worker.log_event(TOPIC, {"token": token, "kind": kind, "pid": os.getpid(), "worker": worker.address,
                                 "executing": executing, **info})
    except Exception:  # not on a worker, or no scheduler to tell: progress only
        pass


def _case_errors() -> tuple[type[BaseException], ...]:
    """Errors that come from the case itself: reported, not retried."""
    from .gas.solver import GasSolverDivergence
    from .simulation import SimulationUnstable

    return (ValueError, SimulationUnstable, GasSolverDivergence)


def _simulate(job: dict, result: dict) -> None:
    from .io.checkpoint import CheckpointError
    from .runner import resume_run, run_case

    outdir = Path(job["outdir"])
    case = case_from_dict(job["case"])
    state = RunFolder(outdir).state(case)
    result["state_before"] = state
    if state == "done":
        return
    summary = None
    if state == "partial":
        try:
            summary = resume_run(outdir, t_end=case.time.t_end, progress=False, figures=job["figures"],
                                 device=case.device)
            result["resumed"] = True
        except CheckpointError as exc:  # unreadable checkpoint: start again
            result["notes"].append(f"checkpoint not usable ({_one_line(exc)}); restarted from t = 0")
            summary = None
    if summary is None:
        if outdir.exists():
            shutil.rmtree(outdir)
        summary = run_case(case, outdir, progress=False, use_cache=job["bed_cache"], figures=job["figures"])
    result["ran"] = True
    if not summary.get("finished"):
        raise RuntimeError(f"{outdir}: the run stopped at t = {summary.get('time')} s before t_end")


def _case_task(job: dict) -> dict:
    """Run (or resume) one case and its analyses on a worker; returns its outcome."""
    t0 = wallclock.monotonic()
    _emit(job["token"], "start", case=job["id"])
    if job.get("threads"):
        import numba

        numba.set_num_threads(min(int(job["threads"]), numba.config.NUMBA_NUM_THREADS))  # this thread only
    result: dict[str, Any] = {"id": job["id"], "status": "done", "error": None, "resumed": False, "ran": False,
                              "pid": os.getpid(), "notes": [], "rows": {}}
    try:
        _simulate(job, result)  # anything else than a case error propagates: Dask retries the task
    except _case_errors() as exc:
        result.update(status="failed", error=_one_line(exc), wall_s=wallclock.monotonic() - t0)
        return result
    outdir = Path(job["outdir"])
    for row in job["rows"]:
        r: dict[str, Any] = {"status": "done", "error": None, "stats": {}}
        adir = None
        if row["options"] is not None:
            adir = _analysis_dir(outdir, row)
            if not _analysis_done(adir, row["options"]):
                from .analysis.report import analyze_run

                (adir / ANALYSIS_RECORD).unlink(missing_ok=True)
                try:
                    analyze_run(outdir, out_dir=adir, **row["options"])
                    _write_json(adir / ANALYSIS_RECORD, {"options": row["options"]})
                except Exception as exc:  # the analysis of a finished run: deterministic, not retried
                    r.update(status="failed", error=f"analysis: {_one_line(exc)}")
        if r["status"] == "done":
            r["stats"] = collect_statistics(outdir, adir, job["statistics"])
        result["rows"][row["id"]] = r
    if any(r["status"] != "done" for r in result["rows"].values()):
        result["status"] = "failed"
        result["error"] = next(r["error"] for r in result["rows"].values() if r["error"])
    result["wall_s"] = wallclock.monotonic() - t0
    return result


# ---------------------------------------------------------------------------------------------- driver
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
        return EXIT_OK if self.n_failed == 0 else EXIT_FAILED


class _Progress:
    """Cases done, running, failed and waiting, one line per change."""

    def __init__(self, total: int, enabled: bool, stream=None, on_event: Callable | None = None):
        self.total = total
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.on_event = on_event
        self.lock = threading.RLock()
        self.done: set[str] = set()
        self.failed: set[str] = set()
        self.running: dict[str, dict] = {}
        self.starts: dict[str, int] = {}
        self.leaving: set[str] = set()  # no longer executing, result not yet here

    def say(self, text: str) -> None:
        if self.enabled:
            with self.lock:
                print(f"[sweep] {text}", file=self.stream, flush=True)

    def status(self) -> str:
        settled = self.done | self.failed
        waiting = self.total - len(settled) - len(self.running) - len(self.leaving - settled)
        return (f"{len(self.done)}/{self.total} done, {len(self.running)} running, {len(self.failed)} failed, "
                f"{waiting} waiting")

    def event(self, kind: str, case_id: str, **info) -> None:
        with self.lock:
            if kind == "start":
                if case_id in self.done or case_id in self.failed:
                    return  # a late event
                self.starts[case_id] = self.starts.get(case_id, 0) + 1
                self.leaving.discard(case_id)
                worker = info.get("worker")
                executing = set(info.get("executing") or ()) | {case_id}
                for other, where in list(self.running.items()):  # what that worker no longer runs
                    if where.get("worker") == worker and other not in executing:
                        del self.running[other]
                        self.leaving.add(other)
                self.running[case_id] = info
                again = self.starts[case_id] > 1
                self.say(f"{'restarted' if again else 'started'} {case_id} on {info.get('worker', '?')} "
                         f"(pid {info.get('pid', '?')}){' - attempt ' + str(self.starts[case_id]) if again else ''}"
                         f" | {self.status()}")
            elif kind in ("done", "skipped"):
                self.running.pop(case_id, None)
                self.done.add(case_id)
                extra = info.get("detail", "")
                self.say(f"{kind} {case_id}{extra} | {self.status()}")
            elif kind == "failed":
                self.running.pop(case_id, None)
                self.failed.add(case_id)
                self.say(f"FAILED {case_id}: {info.get('error')} | {self.status()}")
            if self.on_event is not None:
                self.on_event(kind, case_id, info)


def _job(sweep: Sweep, sc: SweepCase, token: str) -> dict:
    return {
        "id": sc.id,
        "token": token,
        "outdir": str(sweep.output / sc.id),
        "case": json.loads(sc.case.model_dump_json(exclude_none=True)),
        "rows": [{"id": r.id, "analysis_id": r.analysis_id, "options": r.analysis_options} for r in sc.rows],
        "statistics": sweep.statistics,
        "figures": sweep.figures,
        "bed_cache": sweep.bed_cache,
        "threads": sweep.threads_per_case,
    }


def _finished_locally(sweep: Sweep, sc: SweepCase) -> dict | None:
    """The rows of a case whose run and analyses are already in its folder, else None."""
    outdir = sweep.output / sc.id
    try:
        if RunFolder(outdir).state(sc.case) != "done":
            return None
    except (ValueError, FileNotFoundError):
        return None  # the task reports the foreign folder
    rows = {}
    for r in sc.rows:
        adir = None
        if r.analysis_options is not None:
            adir = _analysis_dir(outdir, r)
            if not _analysis_done(adir, r.analysis_options):
                return None
        rows[r.id] = {"status": "done", "error": None,
                      "stats": collect_statistics(outdir, adir, sweep.statistics)}
    return rows


def _make_client(scheduler: str | None, workers: int | None, n_tasks: int):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the dependency is declared
        raise RuntimeError(f"the sweep needs Dask distributed: pip install 'dask[distributed]' ({exc})") from None
    import logging

    if scheduler:
        client = Client(scheduler, timeout="30s")
        if workers:
            client.wait_for_workers(workers, timeout=300)
        return client, None
    cores = os.cpu_count() or 1
    n = workers or max(1, min(cores, n_tasks))
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0",  # a free port (the dashboard needs bokeh)
                               silence_logs=logging.CRITICAL,  # failures are reported by the sweep itself
                               env={"NUMBA_NUM_THREADS": str(max(1, cores // n))})
    except RuntimeError as exc:
        raise RuntimeError(f"the LocalCluster did not start ({_one_line(exc)}); a script that starts a sweep "
                           "must do so under `if __name__ == \"__main__\":` (worker processes are spawned "
                           "and import the main module)") from None
    return Client(cluster), cluster


def run_sweep(sweep: Sweep | str | Path, *, client=None, scheduler: str | None = None, workers: int | None = None,
              output: str | Path | None = None, progress: bool = True, stream=None,
              on_event: Callable[[str, str, dict], None] | None = None,
              timeout: float | None = None) -> SweepOutcome:
    """Run every case of ``sweep`` not yet done, one Dask task per case, and write the results table.

    ``client``: a connected ``dask.distributed.Client`` to use (left open); otherwise one is made
    for ``scheduler`` (an address) or for a new ``LocalCluster`` of ``workers`` processes
    (default: one per core, at most one per case to run), and closed at the end.
    ``on_event(kind, case_id, info)``: called for "start" (info: worker, pid), "done", "skipped"
    and "failed" (info: error). ``timeout``: seconds after which the cases still running are
    cancelled and reported as failed (default: no limit).
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep, output=output)
    elif output is not None:
        sweep.output = Path(output).absolute()
    t0 = wallclock.monotonic()
    sweep.output.mkdir(parents=True, exist_ok=True)
    if sweep.source is not None and sweep.source != (sweep.output / "sweep.toml").absolute():
        shutil.copyfile(sweep.source, sweep.output / "sweep.toml")  # what was asked, next to the results
    prog = _Progress(len(sweep.cases), progress, stream, on_event)
    outcomes: dict[str, dict] = {}
    prog.say(f"{sweep.name}: {len(sweep.cases)} cases, {len(sweep.rows)} rows -> {sweep.output}")

    to_run: list[SweepCase] = []
    for sc in sweep.cases:
        if sc.error is not None:
            outcomes[sc.id] = {"id": sc.id, "status": "failed", "error": sc.error, "rows": {}}
            prog.event("failed", sc.id, error=sc.error)
            continue
        rows = _finished_locally(sweep, sc)
        if rows is not None:
            outcomes[sc.id] = {"id": sc.id, "status": "done", "error": None, "rows": rows, "skipped": True}
            prog.event("skipped", sc.id, detail=" (already done)")
        else:
            to_run.append(sc)

    if to_run:
        own_client = own_cluster = None
        if client is None:
            client, own_cluster = _make_client(scheduler, workers, len(to_run))
            own_client = client
        token = uuid.uuid4().hex[:12]

        def on_topic(event):
            msg = event[1] if isinstance(event, tuple) and len(event) == 2 else event
            if isinstance(msg, dict) and msg.get("token") == token and msg.get("kind") == "start":
                prog.event("start", msg["case"], worker=msg.get("worker"), pid=msg.get("pid"),
                           executing=msg.get("executing"))

        try:
            from dask.distributed import as_completed

            info = client.scheduler_info()
            prog.say(f"{len(to_run)} to run on {len(info.get('workers', {}))} workers "
                     f"(scheduler {info.get('address')}, dashboard {client.dashboard_link})")
            client.subscribe_topic(TOPIC, on_topic)
            futures = {}
            for sc in to_run:
                fut = client.submit(_case_task, _job(sweep, sc, token), key=f"fluidbed-sweep-{token}-{sc.id}",
                                    retries=sweep.retries, pure=False)
                futures[fut] = sc
            remaining = dict(futures)
            try:
                for fut in as_completed(list(futures), timeout=timeout):
                    remaining.pop(fut, None)
                    _settle(fut, futures[fut], outcomes, prog)
            except TimeoutError:
                for fut, sc in remaining.items():
                    fut.cancel()
                    outcomes[sc.id] = {"id": sc.id, "status": "failed", "rows": {},
                                       "error": f"not finished within the sweep's timeout of {timeout:g} s"}
                    prog.event("failed", sc.id, error=outcomes[sc.id]["error"])
        finally:
            try:
                client.unsubscribe_topic(TOPIC)
            except Exception:
                pass
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()

    rows = _table_rows(sweep, outcomes)
    table = sweep.output / "results.csv"
    _write_table(table, sweep, rows)
    plot = None
    if sweep.plot:
        plot = _plot(sweep.output / "results.png", sweep, rows)
    wall = wallclock.monotonic() - t0
    n_skipped = sum(bool(o.get("skipped")) for o in outcomes.values())
    n_ran = sum(bool(o.get("ran")) for o in outcomes.values())
    summary_path = sweep.output / "sweep.json"
    _write_json(summary_path, {
        "name": sweep.name, "description": sweep.description, "output": str(sweep.output),
        "parameters": sweep.parameters, "statistics": sweep.statistics, "wall_time_s": wall,
        "cases": [{"id": sc.id, "params": sc.params, **{k: v for k, v in outcomes.get(sc.id, {}).items()
                                                        if k not in ("rows", "id")}} for sc in sweep.cases],
        "rows": rows,
    })
    out = SweepOutcome(rows=rows, output=sweep.output, table=table, plot=plot, summary=summary_path, wall_s=wall,
                       n_cases=len(sweep.cases), n_skipped=n_skipped, n_ran=n_ran)
    prog.say(f"finished in {wall:.1f} s: {out.n_done} rows done, {out.n_failed} failed; table {table}")
    return out


def _settle(fut, sc: SweepCase, outcomes: dict, prog: _Progress) -> None:
    if fut.status == "finished":
        res = fut.result()
    else:
        try:
            exc = fut.exception()
        except BaseException as e:  # cancelled
            exc = e
        res = {"id": sc.id, "status": "failed", "rows": {}, "error": f"{type(exc).__name__}: {_one_line(exc)}"}
    outcomes[sc.id] = res
    if res["status"] == "done":
        detail = f" ({res.get('wall_s', 0):.1f} s{', resumed' if res.get('resumed') else ''}"
        detail += "" if res.get("ran") else ", analysis only"
        prog.event("done", sc.id, detail=detail + ")")
    else:
        prog.event("failed", sc.id, error=res["error"])
    fut.release()


def _table_rows(sweep: Sweep, outcomes: dict[str, dict]) -> list[dict]:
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
            label = ", ".join(f"{p.split('.')[-1]}={_fmt(v)}" for p, v in zip(others, key)) or None
            ax.plot(xv, [p[1] for p in pts], marker="o", label=label)
        if categorical:
            ax.set_xticks(range(len(xs_all)), [_fmt(v) for v in xs_all], rotation=30)
        ax.set_xlabel(x or "case")
        ax.set_ylabel(stat)
        ax.grid(True, alpha=0.3)
        if others and i == 0:
            ax.legend(fontsize="small")
    fig.suptitle(f"sweep {sweep.name}")
    fig.savefig(path, dpi=110)
    return path


# ---------------------------------------------------------------------------------------------- CLI
def sweep_command(path, scheduler: str | None = None, workers: int | None = None, progress: bool = True,
                  output: str | None = None) -> int:
    """``fluidbed sweep``: 0 every row done, 1 some case or row failed, 2 a bad sweep file, 128 + the signal
    when SIGINT or SIGTERM stopped it."""
    try:
        sweep = load_sweep(path, output=output)
    except SweepError as exc:
        print(f"fluidbed: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if workers is not None and workers < 1:
        print("fluidbed: error: --workers must be at least 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        outcome = run_sweep(sweep, scheduler=scheduler, workers=workers, progress=progress)
    except KeyboardInterrupt as exc:
        from .interrupt import signal_of

        print("fluidbed: sweep interrupted; run it again to continue (finished cases are kept, "
              "started ones resume from their checkpoints)", file=sys.stderr)
        return 128 + signal_of(exc)
    except (OSError, RuntimeError, TimeoutError) as exc:
        print(f"fluidbed: sweep failed: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    print(f"sweep folder: {outcome.output}")
    print(f"  results table: {outcome.table}")
    if outcome.plot is not None:
        print(f"  plot:          {outcome.plot}")
    print(f"  rows: {outcome.n_done} done, {outcome.n_failed} failed ({outcome.n_skipped} cases already done, "
          f"{outcome.n_ran} run)")
    for row in outcome.rows:
        if row["status"] != "done":
            print(f"  FAILED {row['case_id']}: {row['error']}")
    return outcome.exit_code


def _cmd_sweep(args) -> int:
    return sweep_command(args.sweep, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet,
                         output=args.output)


def add_sweep_arguments(subparser) -> None:
    """The arguments of ``fluidbed sweep`` (sets ``func`` so that ``args.func(args)`` runs it)."""
    subparser.add_argument("sweep", help="sweep file (.toml)")
    subparser.add_argument("--scheduler", metavar="ADDRESS",
                           help="address of a running Dask scheduler, e.g. tcp://scheduler-host:8786 "
                                "(default: a LocalCluster on this machine)")
    subparser.add_argument("--workers", type=int, metavar="N",
                           help="worker processes of the LocalCluster (default: one per core); with "
                                "--scheduler: wait for N workers before starting")
    subparser.add_argument("-o", "--output", help="output folder (default: the sweep file's 'output', else ./NAME)")
    subparser.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    subparser.set_defaults(func=_cmd_sweep)
