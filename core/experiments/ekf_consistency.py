"""Is the EKF's pose bound a bound? A consistency check of :mod:`core.control.estimation` under the
robustness sweep's disturbances (paper Sec 4.6.1, strategy (a)).

The EKF replaces a noisy localiser only, so every condition here has the sweep's pose noise, alone
or with one other disturbance, and ``combined`` is the sweep's own. Each run tracks the sweep's
scenario (:func:`core.experiments.robustness.world_for`) with the ``all`` variant's DWA (safety
filter, delay compensation, speed-change penalty) and the filter under test, and logs per control
step the true position error, the filter's bound (:meth:`~core.control.estimation.Ekf.pose_error_bound_m`)
and the position NEES (normalised estimation error squared, ``e' P_xy^-1 e``).

A consistent filter's NEES is chi-square with 2 degrees of freedom: mean 2, above 11.6 (the
99.7 % quantile, the bound's 3.44 sigma squared) at 0.3 % of the steps (Bar-Shalom, Li and
Kirubarajan 2001, Estimation with Applications to Tracking and Navigation, Sec 5.4). The steps of
one run are correlated, so these are descriptive rates, not a test of independent samples.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

CHI2_2_997 = -2.0 * math.log(1.0 - 0.997)
"""The 99.7 % quantile of chi-square with 2 degrees of freedom (11.62 = 3.41^2)."""


def consistency_conditions() -> dict[str, Any]:
    """The check's conditions: name -> :class:`~core.control.disturbances.Disturbances` (seed 0)."""
    from .robustness import CONDITIONS

    pose = CONDITIONS["pose"].disturbances
    out = {"pose": pose}
    for other in ("delay", "slip", "turning", "sensing"):
        out[f"pose+{other}"] = dataclasses.replace(pose, actuation=CONDITIONS[other].disturbances.actuation,
                                                   sensing=CONDITIONS[other].disturbances.sensing)
    out["combined"] = CONDITIONS["combined"].disturbances
    return out


def _dwa_for(dist, resolution_m: float):
    """The ``all`` variant's DWA for ``dist`` (as :func:`core.experiments.robustness.dwa_params`)."""
    from ..control.dwa import DwaParams
    from ..control.safety_filter import bounds_for
    from .robustness import VARIANTS

    over = dict(VARIANTS["all"].dwa)
    over["latency_steps"] = int(dist.actuation.delay_steps)
    p = dataclasses.replace(DwaParams(), **over)
    return p.with_filter(bounds_for(dist, resolution_m=float(resolution_m), base=p.filter))


FILTERS = ("main", "dd", "informed")
"""The filters compared: ``main`` the EKF before this check (``EkfParams(divided_differences=False,
scan_prior_map=False)``: the scan linearised over a quarter cell against the grown known map, no
slip-bias or localiser-error state), ``dd`` the default
``EkfParams()`` (the scan linearised over the pose's deviation), ``informed`` the default told the
disturbance bounds (:func:`~core.control.estimation.ekf_for`: slip-bias and localiser-error states),
as the sweep's EKF variants run it."""


def ekf_params_for(filter_name: str, dist):
    """The :class:`~core.control.estimation.EkfParams` of one of :data:`FILTERS` under ``dist``."""
    from ..control.estimation import EkfParams, ekf_for

    if filter_name not in FILTERS:
        raise ValueError(f"filter_name must be one of {', '.join(FILTERS)}, got {filter_name!r}")
    if filter_name == "main":
        return EkfParams(divided_differences=False, scan_prior_map=False)
    return EkfParams() if filter_name == "dd" else ekf_for(dist)


def run_consistency(map_name: str, seed: int, condition: str, filter_name: str = "informed") -> dict:
    """One run of ``condition`` (of :func:`consistency_conditions`) with one of :data:`FILTERS`:
    its consistency figures."""
    from ..control.tracking_run import simulate_disturbed
    from .robustness import PLAN_MARGIN_M, variant_advice, world_for

    conds = consistency_conditions()
    if condition not in conds:
        raise ValueError(f"unknown condition {condition!r}; choose from {', '.join(conds)}")
    dist = dataclasses.replace(conds[condition], seed=int(seed))
    _spec, grid, pp, sc = world_for(map_name, int(seed))
    rec: dict = {"map": map_name, "seed": int(seed), "condition": condition, "filter": filter_name}
    if sc is None:
        return dict(rec, steps=0)
    est = ekf_params_for(filter_name, dist)
    res, _world = simulate_disturbed(grid, sc, disturbances=dist, dwa=_dwa_for(dist, grid.resolution), record_fan=False,
                                     advice=variant_advice("all"), estimator=est, replan_margin_m=PLAN_MARGIN_M)
    log = res.estimate_log
    err, bound, nees = (log[:, 0], log[:, 1], log[:, 2]) if len(log) else (np.zeros(0),) * 3
    return dict(rec, steps=int(len(log)), exceeded=int((err > bound).sum()), nees_sum=float(nees.sum()),
                nees_over=int((nees > CHI2_2_997).sum()), err_max_m=float(err.max()) if len(err) else math.nan,
                bound_median_m=float(np.median(bound)) if len(bound) else math.nan,
                success=bool(res.metrics.success), at_fault=int(res.metrics.collisions), reason=res.metrics.reason)


def summarise(records: Sequence[dict]) -> list[dict]:
    """Per (condition, filter): steps, the fraction of steps the error exceeded the bound, mean
    NEES (2 if consistent), the fraction of NEES above :data:`CHI2_2_997` (0.003 if consistent),
    per-run exceed fractions (min / median / max), the largest error, successes and at-fault runs."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        if r.get("steps", 0):
            groups.setdefault((r["condition"], r["filter"]), []).append(r)
    out = []
    for (c, f), rs in groups.items():
        steps = sum(r["steps"] for r in rs)
        per = [r["exceeded"] / r["steps"] for r in rs]
        out.append({"condition": c, "filter": f, "runs": len(rs), "steps": steps,
                    "exceed_frac": sum(r["exceeded"] for r in rs) / steps,
                    "exceed_run_min": min(per), "exceed_run_median": float(np.median(per)), "exceed_run_max": max(per),
                    "nees_mean": sum(r["nees_sum"] for r in rs) / steps,
                    "nees_over_frac": sum(r["nees_over"] for r in rs) / steps,
                    "err_max_m": max(r["err_max_m"] for r in rs),
                    "bound_median_m": float(np.median([r["bound_median_m"] for r in rs])),
                    "successes": sum(r["success"] for r in rs), "at_fault": sum(r["at_fault"] > 0 for r in rs)})
    return out


def format_table(rows: Sequence[dict]) -> str:
    """A Markdown table of :func:`summarise`'s rows."""
    head = ("| condition | filter | runs | steps | error > bound | per run (min / median / max) | mean NEES (2) "
            "| NEES > 11.6 (0.3 %) | max error | median bound | success | at-fault runs |\n|" + "---|" * 12)
    lines = [head]
    for r in rows:
        lines.append(f"| {r['condition']} | {r['filter']} | {r['runs']} | {r['steps']} | {100 * r['exceed_frac']:.1f} % "
                     f"| {100 * r['exceed_run_min']:.0f} / {100 * r['exceed_run_median']:.0f} / "
                     f"{100 * r['exceed_run_max']:.0f} % | {r['nees_mean']:.2f} | {100 * r['nees_over_frac']:.1f} % "
                     f"| {100 * r['err_max_m']:.1f} cm | {100 * r['bound_median_m']:.1f} cm | {r['successes']} / {r['runs']} "
                     f"| {r['at_fault']} |")
    return "\n".join(lines)
