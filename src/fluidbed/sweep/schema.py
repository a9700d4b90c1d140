"""The sweep file as written: its keys and types, its range tables, and which names it may use.

Everything here checks what a sweep file says before anything is expanded: the pydantic schema of the
file (:class:`SweepFile`, unknown keys named with the nearest valid one), a parameter's range table
(:class:`Range`), and whether a dotted name is a key of the case schema (``gas.u0``) or an option of
:func:`fluidbed.analysis.report.analyze_run` (``analysis.threshold``). Errors are :class:`SweepError`,
one line per problem. The expansion into cases and rows is :mod:`fluidbed.sweep.plan`.
"""

from __future__ import annotations

import difflib
import inspect
import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..case import Case

__all__ = ["SweepError", "SweepFile", "Range", "TableOptions", "MAX_ROWS", "validation_message", "flatten",
           "check_case_key", "check_key", "analysis_options"]

MAX_ROWS = 100_000
"""The most rows (and values of one parameter) a sweep may have."""
_RANGE_KEYS = {"start", "stop", "step", "num", "log"}
_EXCLUDED_ANALYSIS = {"run_dir", "out_dir", "movie"}
_NAME = r"^[A-Za-z0-9_.\-]+$"


class SweepError(ValueError):
    """A sweep file that cannot be used; the message names the key and what is wrong."""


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


def _round(v: float) -> float:
    return float(f"{v:.12g}")


def validation_message(exc: ValidationError) -> str:
    lines = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "sweep"
        if e["type"] == "extra_forbidden":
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


def _is_range(value: Any) -> bool:
    return isinstance(value, dict) and bool(value) and set(value) <= _RANGE_KEYS and "start" in value


def flatten(table: dict[str, Any], where: str, prefix: str = "", ranges: bool = True) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (ranges and _is_range(v)):
            if not v:
                raise SweepError(f"{where}.{key}: an empty table")
            out.update(flatten(v, where, key + ".", ranges))
        else:
            if key in out:
                raise SweepError(f"{where}.{key}: given twice")
            out[key] = v
    return out


def analysis_options() -> list[str]:
    from ..analysis.report import analyze_run

    return [p for p in inspect.signature(analyze_run).parameters if p not in _EXCLUDED_ANALYSIS]


def check_case_key(key: str, where: str) -> None:
    """Raise SweepError unless ``key`` (dotted) names a value of the case schema."""
    model: Any = Case
    parts = key.split(".")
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


def check_key(key: str, where: str, options: list[str] | None) -> None:
    if key.startswith("analysis."):
        opts = options if options is not None else analysis_options()
        name = key[len("analysis."):]
        if name not in opts:
            near = difflib.get_close_matches(name, opts, n=1)
            hint = f"; did you mean 'analysis.{near[0]}'?" if near else ""
            raise SweepError(f"{where}: '{key}' is not an analysis option{hint} (options: {', '.join(opts)})")
        return
    check_case_key(key, where)
