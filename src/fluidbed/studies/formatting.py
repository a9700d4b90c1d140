"""Number formats shared by the studies' Markdown reports, and the report folder they write."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

__all__ = ["fraction", "duration", "number", "table_row", "table_head", "with_notes", "write_report_folder"]


def fraction(x: float | None) -> str:
    """A load ratio as "1/N" below 1 (N rounded, thousands separated), else 3 significant digits; "--" for
    None, NaN, infinities and ratios <= 0."""
    if x is None or not math.isfinite(x) or x <= 0:
        return "--"
    return f"1/{1.0 / x:,.0f}" if x < 1 else f"{x:.3g}"


def duration(s: float) -> str:
    """A duration given in seconds, in the largest of years, days, h, min and s that it reaches (3 digits)."""
    for unit, size in (("years", 3.156e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= size:
            return f"{s / size:,.3g} {unit}"
    return f"{s:.3g} s"


def number(v, fmt: str = ".3g") -> str:
    """``format(v, fmt)``, or an em dash for None."""
    return "—" if v is None else format(v, fmt)


def table_row(*cells) -> str:
    """One line of a Markdown table: the cells (``str`` of each) between bars."""
    return "| " + " | ".join(map(str, cells)) + " |"


def table_head(*columns: str) -> list[str]:
    """The first two lines of a Markdown table with these column headings."""
    return [table_row(*columns), "|" + "---|" * len(columns)]


def with_notes(lines: list[str], heading: str, notes: str | None) -> str:
    """``lines`` as one text, with the hand-written ``notes`` (when there are any) under ``heading`` at the end."""
    if notes:
        lines = [*lines, heading, "", notes.strip(), ""]
    return "\n".join(lines)


def write_report_folder(results: dict, out_dir: str | Path, readme: Callable[[dict], str]) -> None:
    """Write ``README.md`` (``readme(results)``) and ``results.json`` into ``out_dir``; a ``discussion.md`` there
    (hand-written notes, kept across regenerations) is put into ``results["discussion"]`` first, for the README."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if (out_dir / "discussion.md").exists():
        results["discussion"] = (out_dir / "discussion.md").read_text(encoding="utf-8")
    (out_dir / "README.md").write_text(readme(results), encoding="utf-8")
    (out_dir / "results.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
