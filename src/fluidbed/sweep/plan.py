"""The plan of a sweep: a sweep file expanded into its cases, its rows and the names of their folders.

:func:`load_sweep` reads a sweep file (TOML; the format: :mod:`fluidbed.sweep`), checks it against
:mod:`fluidbed.sweep.schema` and expands the parameter grid (a full factorial, zipped groups within it,
or every list zipped) into a :class:`Sweep`: the base case with ``[set]`` and ``t_end`` applied, one
:class:`SweepCase` per combination of the case parameters (one simulation, checked before any worker
runs it: :func:`fluidbed.checks.preflight`) and one :class:`SweepRow` per case and analysis variant.

Names: a case's id (and the name of its run folder ``OUTPUT/<case id>/``) is its parameter values in
the order of the sweep file, ``gas.u0=1.5__similarity.K=2`` (:func:`make_id`); an analysis variant
of it is written to ``OUTPUT/<case id>/analysis-<variant id>/``, the one analysis of a sweep without
``analysis.*`` parameters to ``OUTPUT/<case id>/analysis/`` (:func:`analysis_folder`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..case import Case, CaseError, case_from_dict, editable, embedded_cases, load_embedded, read_toml, set_key
from .schema import (
    MAX_ROWS,
    Range,
    SweepError,
    SweepFile,
    analysis_options,
    check_case_key,
    check_key,
    flatten,
    validation_message,
)

__all__ = ["Sweep", "SweepCase", "SweepRow", "load_sweep", "sweep_from_dict", "make_id", "fmt_value",
           "analysis_folder", "one_line"]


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

    def folder(self, case: SweepCase) -> Path:
        """The run folder of ``case``: ``OUTPUT/<case id>``."""
        return self.output / case.id

    @property
    def case_params(self) -> list[str]:
        """The parameters that are case keys (the others, ``analysis.*``, vary the analysis of a case)."""
        return [k for k in self.parameters if not k.startswith("analysis.")]


def one_line(exc: BaseException | str) -> str:
    """An error message on one line (its lines joined by "; ")."""
    text = str(exc).strip() or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def fmt_value(value: Any) -> str:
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


def make_id(params: dict[str, Any]) -> str:
    """The id of a parameter combination: ``key=value`` joined by ``__`` (a hash shortens a long one)."""
    text = "__".join(f"{k}={fmt_value(v)}" for k, v in params.items())
    if len(text) > 150:
        text = text[:100] + "__" + hashlib.sha1(text.encode()).hexdigest()[:10]
    return text


def analysis_folder(case_folder: Path, analysis_id: str | None) -> Path:
    """The folder of a row's analysis in its case's run folder: ``analysis`` or ``analysis-<variant id>``."""
    return case_folder / ("analysis" if analysis_id is None else f"analysis-{analysis_id}")


def _set_case_key(data: dict, key: str, value: Any, where: str) -> None:
    """Set a dotted case key (:func:`fluidbed.case.set_key`: gas.u0_over_umf replaces gas.u0, and so on)."""
    try:
        set_key(data, key, value)
    except CaseError as exc:
        raise SweepError(f"{where}: {exc}") from None


def _values(key: str, spec: Any) -> list:
    """The values of parameter ``key``: its list, or its range table expanded."""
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
        f = fmt_value(v)
        if f in seen and seen[f] != v:
            raise SweepError(f"{where}: the values {seen[f]!r} and {v!r} are the same in a case id ('{f}')")
        seen[f] = v
    return values


def _load_base(base: str | dict, base_dir: Path) -> dict:
    """The base case as a dictionary: an inline table, a case file (relative to ``base_dir``) or an embedded case."""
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


def _base_case(spec: SweepFile, base_dir: Path) -> tuple[Case, dict[str, Any]]:
    """The base case with ``[set]`` and ``t_end`` applied, and the flattened ``[set]``."""
    base_data = editable(_load_base(spec.base, base_dir))
    overrides = flatten(spec.overrides, "set", ranges=False)
    for key, value in overrides.items():
        if key.startswith("analysis."):
            raise SweepError(f"set.{key}: analysis options belong in [analysis]")
        check_case_key(key, f"set.{key}")
        _set_case_key(base_data, key, value, f"set.{key}")
    if spec.t_end is not None:
        _set_case_key(base_data, "time.t_end", spec.t_end, "t_end")
    try:
        base = case_from_dict(base_data)
    except CaseError as exc:
        raise SweepError("base case: " + "; ".join(str(exc).splitlines())) from None
    return base, overrides


def _axes(spec: SweepFile, params: dict[str, list]) -> list[list[dict[str, Any]]]:
    """The axes of the grid: zipped groups and single parameters, in the order of first appearance; each
    axis a list of {parameter: value} (one per point on it)."""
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
    return axes


def _statistics(spec: SweepFile, enabled: bool, params: dict[str, list]) -> list[str]:
    """The statistics of the table (a default set when the file names none), and a check of ``table.x``."""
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
        raise SweepError(f"table.x: '{x}' is not one of the parameters ({', '.join(params) or 'none'})")
    return stats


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
        raise SweepError(validation_message(exc)) from None
    options = analysis_options()
    base, overrides = _base_case(spec, Path(base_dir))

    # analysis options
    analysis_table = dict(spec.analysis) if spec.analysis is not None else None
    enabled = analysis_table is not None and bool(analysis_table.pop("enabled", True))
    if analysis_table:
        for key in analysis_table:
            check_key(f"analysis.{key}", f"analysis.{key}", options)

    # parameters
    flat = flatten(spec.parameters, "parameters")
    params: dict[str, list] = {}
    for key, value in flat.items():
        check_key(key, f"parameters.{key}", options)
        if key in overrides:
            raise SweepError(f"parameters.{key}: also fixed in [set]")
        params[key] = _values(key, value)
    analysis_params = [k for k in params if k.startswith("analysis.")]
    if analysis_params and not enabled:
        raise SweepError(f"parameters.{analysis_params[0]}: analysis parameters need the analysis "
                         "([analysis] table without enabled = false)")

    # rows and cases: one case per combination of the case parameters, one row per combination of all
    names = list(params)
    axes = _axes(spec, params)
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
        case_id = make_id(case_params) or "base"
        if case_id not in cases:
            data = editable(json.loads(json.dumps(base_dump)))
            for k, v in case_params.items():
                _set_case_key(data, k, v, f"parameters.{k}")
            case, error = None, None
            try:
                case = case_from_dict(data)
                from ..checks import preflight

                preflight(case)  # the scaled numbers, the time step, the fit of the bed: before any worker
            except ValueError as exc:
                case, error = None, one_line(exc)
            cases[case_id] = SweepCase(case_id, case_params, case, error)
        analysis_id = make_id(a_params) if a_params else None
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

    stats = _statistics(spec, enabled, params)
    x = spec.table.x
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
