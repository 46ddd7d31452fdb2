"""Per-run measures of how well a tracking run went, beyond success: path-following error and oscillation.

**Path-following error** (the paper's 3-5 cm turning deviations, Sec 4.6.2): at each control step,
the distance [m] from the robot's *true* centre to the global path it was tracking at that time
(the planned curve, or the latest re-plan); reported as the mean, the 95th percentile and the max.

**Oscillation** (the paper: DWA "local oscillation in about 20% of cases" with pedestrians, Sec
4.6.2). The paper does not define it; ours: the turn rate omega is *significant* when
``|omega| >= omega_threshold_radps`` (0.3 rad/s: a real turn, not noise), and a *reversal* is a
change from a significant left turn to a significant right turn or back (with hysteresis: the
small values in between are skipped). ``oscillation`` is reversals per metre travelled; a run
*oscillates* (a local oscillation episode, the paper's case) when ``episode_reversals`` (3)
reversals fall within ``episode_window_s`` (3 s): left-right-left-right weaving. The fraction of
runs that oscillate is the number to compare with the paper's ~20%.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import param, validate_params
from .path import TrackPath
from .simulate import TrackResult

__all__ = ["OscillationParams", "RunMeasures", "omega_reversals", "path_errors", "measure_run", "wilson_interval"]


@dataclass(frozen=True)
class OscillationParams:
    """How oscillation is detected (ours; the paper gives no definition)."""

    omega_threshold_radps: float = param(
        0.3, unit="rad/s", lo=0.0, lo_open=True, hi=100.0,
        doc="""|omega| [rad/s] from which a turn counts (below: driving straight or noise).""",
        why="""far beyond any turn rate""")
    episode_reversals: int = param(
        3, lo=1, hi=10000,
        doc="""Reversals within ``episode_window_s`` that make an oscillation episode.""",
        why="""any useful count""")
    episode_window_s: float = param(3.0, unit="s", lo=0.0, lo_open=True, hi=3600.0, doc="""Window [s] for an episode.""",
        why="""an hour of simulated time""")

    def __post_init__(self) -> None:
        validate_params(self)


def omega_reversals(t_s: np.ndarray, omega_radps: np.ndarray, threshold_radps: float) -> np.ndarray:
    """Times [s] at which the significant turn direction flips (left <-> right, hysteresis)."""
    t = np.asarray(t_s, dtype=np.float64)
    w = np.asarray(omega_radps, dtype=np.float64)
    sig = np.where(w >= threshold_radps, 1, np.where(w <= -threshold_radps, -1, 0))
    nz = np.flatnonzero(sig)
    if len(nz) < 2:
        return np.zeros(0)
    s = sig[nz]
    flips = nz[1:][s[1:] != s[:-1]]
    return t[flips]


def path_errors(result: TrackResult) -> np.ndarray:
    """``(N,)`` distance [m] of the true centre at each step to the path tracked at that time."""
    traj = result.trajectory
    plans = result.plans
    times = np.array([p[0] for p in plans])
    paths = [TrackPath.from_points(p[1]) for p in plans]
    out = np.empty(len(traj))
    for i, row in enumerate(traj):
        k = max(0, int(np.searchsorted(times, row[0], side="right")) - 1)
        out[i] = paths[k].project(row[1:3])[1]
    return out


@dataclass(frozen=True)
class RunMeasures:
    """The measures of one run."""

    path_error_mean_m: float
    """Mean distance [m] from the true centre to the tracked path."""
    path_error_p95_m: float
    """95th percentile of that distance [m]."""
    path_error_max_m: float
    """Largest distance [m]."""
    reversals: int
    """Significant turn-direction reversals (:func:`omega_reversals`)."""
    oscillation: float
    """Reversals per metre travelled [1/m] (0 when the robot did not move)."""
    oscillating: bool
    """At least one oscillation episode (``episode_reversals`` reversals within the window)."""


def measure_run(result: TrackResult, *, params: OscillationParams = OscillationParams()) -> RunMeasures:
    """Path-following error and oscillation of one :class:`TrackResult`."""
    err = path_errors(result)
    traj = result.trajectory
    rev = omega_reversals(traj[:, 0], traj[:, 5], params.omega_threshold_radps)
    dist = float(result.metrics.distance_m)
    episode = False
    k = params.episode_reversals
    if len(rev) >= k:
        span = rev[k - 1:] - rev[: len(rev) - k + 1]
        episode = bool((span <= params.episode_window_s + 1e-9).any())
    return RunMeasures(
        path_error_mean_m=float(err.mean()),
        path_error_p95_m=float(np.percentile(err, 95)),
        path_error_max_m=float(err.max()),
        reversals=int(len(rev)),
        oscillation=float(len(rev) / dist) if dist > 1e-9 else 0.0,
        oscillating=episode,
    )


def wilson_interval(successes: int, n: int, *, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default); ``(nan, nan)`` for n = 0.

    The bounds are clamped to [0, 1] and hold ``lower <= successes / n <= upper`` exactly: in
    floating point the upper bound for ``successes == n`` would otherwise come out a hair under 1
    (and error bars built as ``p - lower``, ``upper - p`` a hair negative). ValueError unless
    ``0 <= successes <= n``."""
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n = {n}], got {successes!r}")
    p = successes / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (min(max(0.0, c - h), p), max(min(1.0, c + h), p))
