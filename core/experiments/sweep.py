"""The sweep engine: tasks in, flat records out, the same whoever runs them.

A :class:`Task` is one map (experiment, size, obstacle density, seed, start/goal) and the variants
(planners or pipeline modes) to run on it, plus hashable options. :func:`run_task` turns it into a
list of flat records (``dict`` of ``str -> int | float | str | bool | None``), one per variant. It is
a pure function of the task: the map comes from the seed, every planner is deterministic and the
stochastic stages take their seed from the task. Only wall-clock fields (names ending in
``time_s``) differ from run to run; :func:`comparable` drops them for equality checks.

:func:`run_sweep` runs a list of tasks serially, on a local process pool (``workers > 1``) or on a
dask.distributed cluster (``scheduler=ADDRESS`` or a ``distributed.Client``), in chunks of several
maps per job to amortise the per-job overhead, with a tqdm progress bar on stderr. Records come back
in task order whichever way they ran.

A task names its own runner (:attr:`Task.runner`, a module-level function, pickled by reference)
and the kernels to compile before its first run in a process (:attr:`Task.warm`, parts of
:func:`core.warmup.warmup`), so a worker on another machine needs only ``spraypath`` installed, not
the caller's objects; a task without a runner may name one as ``"package.module:function"``. The
engine knows no experiment: :mod:`.runners` and :mod:`.robustness` build their tasks.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import math
import multiprocessing as mp
import os
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Protocol, Sequence

__all__ = [
    "Task",
    "SweepTask",
    "Record",
    "SweepError",
    "run_task",
    "run_chunk",
    "run_sweep",
    "comparable",
    "is_timing_field",
    "chunked",
]

Record = dict[str, Any]
"""One flat result row: scalar values only (int, float, str, bool or None)."""

TIMING_SUFFIX = "time_s"
"""Fields whose name ends with this are wall-clock times: the only values that vary between runs."""


class SweepTask(Protocol):
    """What :func:`run_sweep` runs: :class:`Task`, or another frozen, picklable task (such as
    :class:`core.experiments.robustness.RobustTask`) with a ``runner`` or an ``experiment`` naming one."""

    @property
    def experiment(self) -> str: ...

    @property
    def warm(self) -> tuple[str, ...]: ...


class SweepError(ValueError):
    """A sweep that cannot run: unknown experiment, dask missing, scheduler unreachable.

    A ValueError, so ``spraypath experiment`` prints it as one line and exits 2.
    """


@dataclass(frozen=True)
class Task:
    """One map and the variants to run on it. Frozen and picklable; the result depends only on it."""

    experiment: str
    """Experiment name (``table4``, ``table5``, ``pipeline``; the records' ``experiment`` field), or
    ``"pkg.mod:func"`` naming the runner when :attr:`runner` is None."""
    size: int
    """Map side [cells]; maps are ``size x size``. Must be >= 5."""
    density: float
    """Obstacle fraction in [0, 1)."""
    seed: int
    """Map seed (the paper's ``rng(seed)``); stochastic stages derive their seeds from it. >= 0."""
    variants: tuple[str, ...]
    """Planner names or pipeline modes to run on this map, in order."""
    start: tuple[int, int] | None = None
    """Start cell ``(x, y)``; ``None`` = the paper's start for this size."""
    goal: tuple[int, int] | None = None
    """Goal cell ``(x, y)``; ``None`` = the paper's goal for this size."""
    options: tuple[tuple[str, Any], ...] = ()
    """Hashable ``(name, value)`` options for the runner (e.g. ``("corner_cutting", True)``)."""
    runner: Callable[["Task"], list[Record]] | None = None
    """``runner(task) -> records``: a module-level function (picklable by reference)."""
    warm: tuple[str, ...] = ()
    """Parts of :func:`core.warmup.warmup` to prepare before the first run in a process, so no JIT
    time lands in a timed search (``()``: none)."""

    def __post_init__(self) -> None:
        if not isinstance(self.experiment, str) or not self.experiment:
            raise ValueError(f"experiment must be a non-empty name, got {self.experiment!r}")
        if int(self.size) != self.size or self.size < 5:
            raise ValueError(f"size must be an integer >= 5 [cells], got {self.size!r}")
        d = float(self.density)
        if not math.isfinite(d) or not 0.0 <= d < 1.0:
            raise ValueError(f"density must be a fraction in [0, 1), got {self.density!r}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not self.variants:
            raise ValueError("variants must name at least one planner or mode")
        object.__setattr__(self, "size", int(self.size))
        object.__setattr__(self, "density", d)
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "variants", tuple(str(v) for v in self.variants))
        object.__setattr__(self, "options", tuple((str(k), v) for k, v in self.options))

    def option(self, name: str, default: Any = None) -> Any:
        """The value of option ``name`` (``default`` when absent)."""
        for k, v in self.options:
            if k == name:
                return v
        return default


def _runner(task: Any) -> Callable[[Any], list[Record]]:
    """The task's runner: :attr:`Task.runner`, else the ``"module:function"`` its experiment names."""
    fn = getattr(task, "runner", None)
    if fn is not None:
        return fn
    name = str(getattr(task, "experiment", ""))
    if ":" in name:
        mod, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as exc:
            raise SweepError(f"cannot import runner {name!r}: {exc}") from exc
    raise SweepError(f"unknown experiment {name!r}: the task names no runner (build tasks with "
                     "core.experiments.build_tasks, or give 'module:function')")


def run_task(task: SweepTask) -> list[Record]:
    """Run one task: a list of flat records, one per variant (pure function of ``task``)."""
    runner = _runner(task)
    if task.warm:
        from ..warmup import warmup

        warmup(*task.warm)
    return runner(task)


def run_chunk(tasks: Sequence[SweepTask]) -> list[list[Record]]:
    """Run several tasks in one job (what a pool or dask worker receives). Each worker process is
    one of several on the machine's cores, so its kernels (Q-learning repairs, B-spline checks) run
    on one thread (:func:`core.threads.threads_cap`; the records are the same for any count)."""
    from ..threads import threads_cap

    with threads_cap(1):
        return [run_task(t) for t in tasks]


def chunked(items: Sequence[Any], size: int) -> list[list[Any]]:
    """``items`` in consecutive chunks of ``size`` (the last may be shorter)."""
    size = max(1, int(size))
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


def is_timing_field(name: str) -> bool:
    """True for wall-clock fields (``time_s``, ``search_time_s``, ...), excluded from equality."""
    return name.endswith(TIMING_SUFFIX)


def comparable(records: Iterable[Record]) -> list[Record]:
    """``records`` without their wall-clock fields, NaN and "" as None (as a CSV round trip gives)."""
    out = []
    for r in records:
        out.append(
            {
                k: (None if (isinstance(v, float) and math.isnan(v)) or v == "" else v)
                for k, v in r.items()
                if not is_timing_field(k)
            }
        )
    return out


# ----------------------------------------------------------------------------------- executors
def _progress(total: int, enabled: bool, desc: str):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm comes with viser
        return _NullBar()
    return tqdm(total=total, disable=not enabled, file=sys.stderr, desc=desc, unit="map", leave=False, dynamic_ncols=True)


class _NullBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


@dataclass
class _Collector:
    n_tasks: int
    results: list[list[Record] | None] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.results = [None] * self.n_tasks

    def put(self, first_index: int, chunk_results: list[list[Record]]) -> None:
        for i, recs in enumerate(chunk_results):
            self.results[first_index + i] = recs

    def records(self) -> list[Record]:
        out: list[Record] = []
        for recs in self.results:
            assert recs is not None
            out.extend(recs)
        return out


def _default_chunk(n_tasks: int, n_slots: int) -> int:
    """About four jobs per worker slot: enough to balance load, few enough to amortise overhead."""
    return max(1, math.ceil(n_tasks / max(1, 4 * n_slots)))


def _pool_context():
    # fork shares the parent's imported modules (numba, scipy) with the workers; it is the Linux
    # default. Elsewhere use spawn.
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods and sys.platform.startswith("linux") else "spawn")


def _connect(scheduler: Any, timeout_s: float):
    """A ``(client, owned)`` pair for ``scheduler``: an address, ``local[:N]``, or a Client."""
    try:
        import distributed
    except ImportError as exc:
        raise SweepError(
            "--scheduler needs dask.distributed, which is not installed: pip install 'spraypath[dask]'"
        ) from exc
    if isinstance(scheduler, distributed.Client):
        return scheduler, None
    address = str(scheduler)
    if address == "local" or address.startswith("local:"):
        n = address.partition(":")[2]
        try:
            n_workers = int(n) if n else (os.cpu_count() or 1)
        except ValueError:
            raise SweepError(f"--scheduler {address!r}: expected local or local:N with N a worker count") from None
        if n_workers < 1:
            raise SweepError(f"--scheduler {address!r}: worker count must be >= 1")
        cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return distributed.Client(cluster), cluster
    try:
        client = distributed.Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from exc
    return client, client


def run_sweep(
    tasks: Sequence[SweepTask],
    *,
    workers: int = 1,
    scheduler: Any = None,
    progress: bool = False,
    chunk_size: int | None = None,
    connect_timeout_s: float = 10.0,
    desc: str = "sweep",
) -> list[Record]:
    """Run ``tasks`` and return their records in task order.

    ``scheduler`` (a dask.distributed address such as ``tcp://host:8786``, ``local`` / ``local:N``
    for a throw-away LocalCluster, or a ``distributed.Client``) sends the work to Dask; otherwise
    ``workers > 1`` uses a local process pool and ``workers == 1`` runs in this process. The records
    are identical in all three cases except for their ``*time_s`` fields.
    """
    tasks = list(tasks)
    if int(workers) != workers or workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    for t in tasks:
        _runner(t)  # fail early, in the caller, on a task without a runner
    col = _Collector(len(tasks))
    bar = _progress(len(tasks), progress, desc)
    try:
        if scheduler is not None:
            _run_dask(tasks, scheduler, col, bar, chunk_size, connect_timeout_s)
        elif workers > 1 and len(tasks) > 1:
            _run_pool(tasks, int(workers), col, bar, chunk_size)
        else:
            for i, t in enumerate(tasks):
                col.put(i, [run_task(t)])
                bar.update(1)
    finally:
        bar.close()
    return col.records()


def _run_pool(tasks: list[SweepTask], workers: int, col: _Collector, bar, chunk_size: int | None) -> None:
    size = chunk_size or _default_chunk(len(tasks), workers)
    chunks = chunked(range(len(tasks)), size)
    with cf.ProcessPoolExecutor(max_workers=min(workers, len(chunks)), mp_context=_pool_context()) as ex:
        futs = {ex.submit(run_chunk, [tasks[i] for i in idx]): idx for idx in chunks}
        for fut in cf.as_completed(futs):
            idx = futs[fut]
            col.put(idx[0], fut.result())
            bar.update(len(idx))


def _run_dask(tasks: list[SweepTask], scheduler: Any, col: _Collector, bar, chunk_size: int | None, timeout_s: float) -> None:
    client, owned = _connect(scheduler, timeout_s)
    import distributed

    try:
        n_slots = max(1, sum(client.nthreads().values()))
        size = chunk_size or _default_chunk(len(tasks), n_slots)
        chunks = chunked(range(len(tasks)), size)
        futs = client.map(run_chunk, [[tasks[i] for i in idx] for idx in chunks], pure=False)
        where = {f.key: idx for f, idx in zip(futs, chunks)}
        for fut in distributed.as_completed(futs):
            idx = where[fut.key]
            col.put(idx[0], fut.result())
            bar.update(len(idx))
    finally:
        if owned is not None:
            if owned is not client:  # a LocalCluster we started
                client.close()
            owned.close()
