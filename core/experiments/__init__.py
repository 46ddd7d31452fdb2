"""Experiments: the paper's Tables 4-5 and the pipeline ablations as seeded, reproducible sweeps.

* :mod:`.paper_tables`: the paper's Tables 4 and 5 as data, and its own consistency checks.
* :mod:`.sweep`: tasks -> flat records, serial, on a process pool or on a dask.distributed cluster.
* :mod:`.runners`: the experiments (``table4``, ``table5``, ``pipeline``): their tasks and runners.
* :mod:`.robustness`: DWA tracking under disturbances, its tasks and runner.
* :mod:`.analysis`: means/stds over paired maps, ratios, verdicts on the paper's claims.
* :mod:`.report`: the output folder (report.md, CSVs, PNG plots).
"""

from .analysis import CLAIMS as CLAIMS
from .analysis import evaluate_claims as evaluate_claims
from .analysis import ratios as ratios
from .analysis import summarise as summarise
from .runners import EXPERIMENTS as EXPERIMENTS
from .runners import build_tasks as build_tasks
from .runners import draw_map as draw_map
from .paper_tables import TABLE4 as TABLE4
from .paper_tables import TABLE5 as TABLE5
from .paper_tables import paper_consistency as paper_consistency
from .report import RunInfo as RunInfo
from .report import read_csv as read_csv
from .report import write_report as write_report
from .sweep import SweepError as SweepError
from .sweep import Task as Task
from .sweep import comparable as comparable
from .sweep import run_sweep as run_sweep
from .sweep import run_task as run_task

__all__ = [
    "CLAIMS",
    "EXPERIMENTS",
    "RunInfo",
    "SweepError",
    "TABLE4",
    "TABLE5",
    "Task",
    "build_tasks",
    "comparable",
    "draw_map",
    "evaluate_claims",
    "paper_consistency",
    "ratios",
    "read_csv",
    "run_sweep",
    "run_task",
    "summarise",
    "write_report",
]
