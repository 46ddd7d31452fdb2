"""Write an experiment's output folder: report.md, records.csv, summary.csv, ratios.csv, PNG plots.

The report puts our table beside the paper's (Tables 4-5), the adaptive/traditional ratios of
both, the verdict on each of the paper's claims (computed by :mod:`core.experiments.analysis`, not
written by hand), the paper's own inconsistencies (:func:`paper_tables.paper_consistency`) and the
definitions behind our numbers. Plots need matplotlib (the optional extra ``plots``); without it
the report says so and the rest is written.

This module writes the folder (:func:`write_report`) and the CSV files; the Markdown tables are
in :mod:`._report_tables`, the prose around them (header, verdicts, definitions) in
:mod:`._report_prose`, the plots in :mod:`._report_plots`. Their public names are re-exported here.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Sequence

from ..io.atomic import atomic_open, atomic_write_text
from . import analysis as an
from . import paper_tables as pt
from ._report_plots import _plots
from ._report_prose import (
    _claims_md,
    _consistency_md,
    _decisions_md,
    _header_md,
    _paper_q_md,
    _pipeline_claims_md,
    _verdict_lines,
)
from ._report_prose import RunInfo as RunInfo
from ._report_tables import ABLATION_COLUMNS as ABLATION_COLUMNS
from ._report_tables import ABLATION_LABEL as ABLATION_LABEL
from ._report_tables import PIPELINE_METRICS as PIPELINE_METRICS
from ._report_tables import PLANNER_LABEL as PLANNER_LABEL
from ._report_tables import _ablation_md, _eq7_md, _pipeline_md, _smooth_md, _table4_md, _table5_md
from ._report_tables import _pooled as _pooled
from ._report_tables import markdown_table as markdown_table
from .sweep import Record

__all__ = ["RunInfo", "write_report", "write_csv", "read_csv", "markdown_table", "PIPELINE_METRICS"]


# ------------------------------------------------------------------------------------------ CSV
def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def write_csv(path: Path, rows: Sequence[Record]) -> list[str]:
    """Write ``rows`` (union of keys, first-seen order) to ``path``; return the column names."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with atomic_open(path, "w", newline="") as f:  # a failed write keeps the previous file
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
    return cols


def _parse(v: str) -> Any:
    if v == "":
        return None
    if v in ("True", "False"):
        return v == "True"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def read_csv(path: Path) -> list[Record]:
    """Read a CSV written by :func:`write_csv` back into typed records (ints, floats, bools, None)."""
    with open(path, newline="") as f:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(f)]


# ----------------------------------------------------------------------------------------- main
def write_report(
    out_dir: str | os.PathLike,
    records: Sequence[Record],
    info: RunInfo,
    *,
    title: str = "",
    source: str = "",
    plots: bool = True,
) -> tuple[dict[str, Path], str]:
    """Write the output folder for one experiment.

    Returns ``({"report": path, "records": ..., "summary": ..., ...}, console_text)``; the console
    text is the tables and one verdict line per claim, for the CLI to print.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    exp = info.experiment
    paths: dict[str, Path] = {}
    write_csv(out / "records.csv", records)
    paths["records"] = out / "records.csv"
    metrics = an.ASTAR_METRICS if exp in ("table4", "table5") else PIPELINE_METRICS
    summary = an.summarise(records, metrics=metrics)
    write_csv(out / "summary.csv", summary)
    paths["summary"] = out / "summary.csv"
    all_ratios: list[Record] = an.ratios(summary) if exp in ("table4", "table5") else []
    if all_ratios:
        write_csv(out / "ratios.csv", all_ratios)
        paths["ratios"] = out / "ratios.csv"
    lines = _header_md(info, title, source)
    console: list[str] = []
    labels = list(dict.fromkeys((r.get("params") or "") for r in summary))
    files: list[str] = []
    note = "" if plots else "Plots skipped (--no-plots)."
    for gi, label in enumerate(labels):
        sub = [r for r in summary if (r.get("params") or "") == label]
        rat = [r for r in all_ratios if (r.get("params") or "") == label]
        part: list[str] = []
        if label:
            part += [f"# Parameters: {label}", ""]
        if exp in ("table4", "table5"):
            tables = _table4_md(sub, rat) if exp == "table4" else _table5_md(sub, rat)
            results = an.evaluate_claims(rat, exp)
            part += tables
            part += _claims_md(results, sub, rat, bool(info.options.get("corner_cutting", True)))
            extra = _smooth_md(sub) + _ablation_md(sub) + _eq7_md(sub)
            part += extra
            console += ([f"== {label}"] if label else []) + tables + _eq7_md(sub)
            console += ["Verdicts on the paper's claims (ours vs its band):"] + _verdict_lines(results) + [""]
        else:
            tables = _pipeline_md(sub)
            results_p = an.evaluate_pipeline_claims(sub)
            part += tables + _pipeline_claims_md(results_p) + _paper_q_md(sub)
            console += ([f"== {label}"] if label else []) + tables
            console += ["Verdicts on the paper's pipeline claims:"] + [
                f"  {r.verdict:<9} {r.claim.text} [{r.claim.describe()}]" for r in results_p
            ] + [""]
        if plots:
            sub_dir = out if gi == 0 else out / f"params{gi}"
            sub_dir.mkdir(exist_ok=True)
            fs, note = _plots(sub_dir, exp, sub, rat)
            fs = [str((sub_dir / f).relative_to(out)) for f in fs]
            part += [f"![{f}]({f})" for f in fs] + ([""] if fs else [])
            files += fs
        lines += part
    if exp in ("table4", "table5"):
        lines += _consistency_md()
        checks = pt.paper_consistency()
        bad = sum(not c.consistent for c in checks)
        console.append(f"{bad} of {len(checks)} checks on the paper's own numbers fail "
                       "(report.md, 'The paper's own consistency').")
    lines += _decisions_md(info, records)
    lines += ["## Files", ""]
    lines += [f"- `{p.name}`" for p in paths.values()]
    lines += [f"- `{f}`" for f in files]
    if note:
        lines += ["", note]
    lines.append("")
    atomic_write_text(out / "report.md", "\n".join(lines))
    paths["report"] = out / "report.md"
    for f in files:
        paths[f] = out / f
    return paths, "\n".join(console)
