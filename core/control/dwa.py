"""Dynamic Window Approach (paper Sec 2.4): the window, the rollouts and one control step.

In the order of a control step (:func:`dwa_step`):

1. **Dynamic window.** From the current ``(v, omega)`` and the acceleration limits, the velocities
   reachable within one control period ``dt_s``, clipped to the robot's limits (Sec 3.1:
   v in [0, 1.5] m/s, omega in [-1.5, 1.5] rad/s). ``n_v x n_omega`` pairs are sampled on a grid.
2. **Rollout.** Each pair is held for the prediction horizon (``horizon_s`` = 0.5 s, Sec 3.1) with
   the closed-form arc (the exact limit of Eq 17, :mod:`core.control.robot`), checked every
   ``check_step_m`` of arc length and at least every control period; then a *braking tail* follows
   the same curvature at full deceleration until the robot stops. A pair is admissible only if the
   whole rollout, tail included, keeps the safety bar (:func:`safety_bar`) from the known static map
   (the exact distance to the nearest obstacle *square*, :class:`core.clearance.ClearanceField`) and from the
   known moving obstacles, at their constant-velocity predictions (grown for uncertainty) and where
   they are now. The tail is the classical DWA admissibility condition: the robot can still stop
   before any obstacle it knows of.
3. **Cost.** Weighted sum, each term normalised to about [0, 1]: heading error to the look-ahead
   point on the global path (the smoothed curve when there is one; the farthest point the robot
   can reach in a straight line, :func:`visible_target`), clearance over the horizon, speed below
   the desired speed (which falls near the goal so the robot stops there), and the distance from
   the rollout's end to the path. The cheapest admissible pair wins.
4. **Safety filter** (``safety_filter``, on by default; :mod:`core.control.safety_filter`). The
   admissible samples are checked in cost order: the first whose backup manoeuvre (one period,
   then braking at the limit) keeps radius + margin from every sensed obstacle under the
   worst-case bounds of delay, slip and pose error (``filter_*`` fields), movers grown by their
   worst-case motion, wins; with none the robot brakes at its limit. ``w_speed_change`` adds a
   cost on turn-direction reversals (Sec 4.6.2's speed-change penalty).
5. **No silent sticking** (:class:`core.control.tracker.DwaTracker`; its :class:`RecoveryParams`
   are here). Progress is the arc length of the robot's projection on the path; less than
   ``stuck_progress_m`` over ``stuck_window_s`` is "stuck".
   Recovery is tried in stages (:data:`RECOVERY_STAGES`): escape along a free straight line toward
   the look-ahead point, push the look-ahead further along the path, ask the caller to re-plan; a
   later resumption of progress is "recovered". This is the failure PythonRobotics' DWA leaves to
   its users (its issue #379: the robot faces the goal, an obstacle sits in front, the best
   velocity is 0 for ever; #252 asks whether it can run in real time).

All samples are evaluated in one numba kernel (:func:`_evaluate`); a 21 x 31 step takes about
0.75 ms here, 100-160x faster than a PythonRobotics-style loop (BENCHMARKS.md, "DWA").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np
from numba import njit

from ..clearance.field import EXACT_M, ClearanceField, border_distance, clearance_field, static_clearance, static_clearance_pair
from ..grid import GridMap
from ..params import check_number, param, validate_params
from .path import TrackPath
from .robot import RobotParams, RobotState
from .recovery import RECOVERY_STAGES, RecoveryParams  # re-exported: they lived here
from .rollout_kernels import clear_moving_below, cost_order, obstacles_bad, path_boxes, path_distance2
from .safety_filter import FilterContext, SafetyFilterParams, filter_pick

__all__ = [
    "DwaParams",
    "DwaStep",
    "dwa_step",
    "dynamic_window",
    "visible_target",
    "safety_bar",
    "rollout_reach_m",
    "exact_clearance_needed_m",
    "RecoveryParams",
    "RECOVERY_STAGES",
    "OBSTACLE_COLUMNS",
]

FILTER_BUFFER_M = 0.01
"""With the safety filter on, the DWA's safety bar is at least the filter's static barrier plus
this [m] (while the robot is not already closer; then the DWA's own half-a-margin rule)."""

INSIDE_SLACK_M = 0.002
"""A robot already inside radius + ``hard_margin_m`` (an obstacle sensed late, its cells rounded
outward) may come no closer than its clearance now less this [m]: it can still get away."""

OBSTACLE_COLUMNS = ("x_m", "y_m", "vx_mps", "vy_mps", "radius_m")
"""Columns of the ``(K, 5)`` known-moving-obstacles array that :func:`dwa_step` takes."""


# ====================================================================== DWA
@dataclass(frozen=True)
class DwaParams:
    """DWA sampling, rollout and cost weights. Horizon from the paper (Sec 3.1); the rest ours."""

    horizon_s: float = param(
        0.5, unit="s", lo=0.0, lo_open=True, hi=10.0, source="Sec 3.1",
        doc="""Prediction horizon [s]: how long each sampled (v, omega) is held. Paper Sec 3.1 ("prediction
        time window 0.5").""",
        why="""each rollout is checked every dt_s and every check_step_m for the whole horizon: 10 s is 20
        paper horizons; the rollout points of one decision are also capped (MAX_ROLLOUT_POINTS)""")
    dt_s: float = param(
        0.1, unit="s", lo=0.001, hi="horizon_s",
        doc="""Control period [s]: a new (v, omega) every dt_s; the dynamic window is what the acceleration
        limits reach in dt_s; rollouts are checked at least this often.""",
        why="""a 1 kHz controller; horizon / dt_s rollout steps""")
    n_v: int = param(21, lo=1, hi=1000, doc="""Linear-speed samples across the window (endpoints included).""")
    n_omega: int = param(
        31, lo=1, hi=1000,
        doc="""Angular-speed samples across the window (odd keeps the current omega).""")
    check_step_m: float = param(
        0.1, unit="m", lo=0.001, hi=10.0,
        doc="""Max arc length [m] between collision checks along a rollout.""",
        why="""1 mm between checks; finer steps multiply the rollout points without changing a decision""")
    braking_tail: bool = param(
        True,
        doc="""Also check the full-braking stop after the horizon (the robot can still stop in time).""")
    safety_margin_m: float = param(
        0.05, unit="m", lo="hard_margin_m", hi=10.0,
        doc="""Clearance [m] beyond the robot radius a rollout keeps while it can. Within 1.5 margins of an
        obstacle already, the bar is the current clearance less half a margin (never below
        ``hard_margin_m``), so a robot that arrived at the bar can still edge into a passage exactly
        as wide as the plan said (:func:`safety_bar`).""",
        why="""metres beyond any robot's margin""")
    hard_margin_m: float = param(
        0.01, unit="m", lo=0.0, hi=10.0,
        doc="""Clearance [m] beyond the robot radius no rollout may go below: covers the sampling between
        collision checks (< 3 mm at check_step_m = 0.1 m).""",
        why="""as safety_margin_m""")
    mover_growth_mps: float = param(
        0.3, unit="m/s", lo=0.0, hi=100.0,
        doc="""Growth rate [m/s] of a moving obstacle's predicted disc along the rollout: at rollout time t
        its radius is r + mover_growth_mps * t, for the turns and speed changes a constant-velocity
        prediction misses (Sec 4.6.2: pedestrians change speed and direction). The mover's current
        disc is checked as well (it may stop).""",
        why="""a prediction disc growing faster than any mover""")
    lookahead_m: float = param(
        1.5, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Look-ahead distance [m] along the path from the robot's projection to the heading target.""",
        why="""beyond any path section the DWA follows""")
    clearance_influence_m: float = param(
        1.0, unit="m", lo=0.0, lo_open=True, hi=10.0,
        doc="""Clearance [m] beyond radius + margin at which the clearance cost reaches 0.""",
        why="""the clearance field is built exact up to radius + margins + this, around every rollout""")
    path_distance_scale_m: float = param(
        0.5, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Distance [m] of the rollout's end from the path that costs 1.""",
        why="""beyond any map""")
    w_heading: float = param(1.0, lo=0.0, hi=1e6, doc="""Weight of |heading error to the look-ahead point| / pi.""",
        why="""weights are relative; 1e6 is any useful ratio""")
    w_clearance: float = param(
        0.6, lo=0.0, hi=1e6,
        doc="""Weight of the clearance cost (1 at the safety bar, 0 beyond the influence).""",
        why="""weights are relative; 1e6 is any useful ratio""")
    w_speed: float = param(0.8, lo=0.0, hi=1e6, doc="""Weight of |desired speed - v| / v_max.""",
        why="""weights are relative; 1e6 is any useful ratio""")
    w_path: float = param(
        0.6, lo=0.0, hi=1e6,
        doc="""Weight of the rollout end's distance to the path / path_distance_scale_m.""",
        why="""weights are relative; 1e6 is any useful ratio""")
    goal_slowdown: float = param(
        0.6, lo=0.0, hi=1.0, lo_open=True,
        doc="""Desired speed near the goal is sqrt(2 * goal_slowdown * accel * remaining), so the robot
        arrives with room to stop.""")
    fan_size: int = param(
        15, lo=0, hi=100,
        doc="""Candidate trajectories kept per step for drawing (the chosen one among them).""",
        why="""rollouts kept per step for drawing, per recorded step""")
    safety_filter: bool = param(
        True,
        doc="""Check the chosen command with the safety filter (:mod:`core.control.safety_filter`): its
        backup manoeuvre (the command for one period, then braking at the limit) grown by the
        worst-case tube of ``filter``'s bounds keeps radius + margin from every sensed obstacle,
        movers grown by their worst-case motion; the cheapest command that passes wins, and with
        none the robot brakes at its limit. On by default (ours; beyond the paper). False: the paper's DWA.""")
    filter_margin_m: float = param(
        0.005, unit="m", lo=0.0, hi=10.0,
        doc="""Safety filter: Clearance [m] beyond the robot radius the worst-case disc keeps from static obstacle squares
        (half the DWA's ``hard_margin_m``, so the DWA never leaves the robot inside it without noise).""",
        why="""metres beyond any robot's margin""")
    filter_mover_margin_m: float = param(
        0.02, unit="m", lo=0.0, hi=10.0,
        doc="""Safety filter: Clearance [m] beyond both radii the worst-case disc keeps from a mover's worst-case disc.""",
        why="""metres beyond any robot's margin""")
    filter_mover_speed_mps: float = param(
        1.5, unit="m/s", lo=0.0, hi=100.0, source="Sec 4.6.2",
        doc="""Safety filter: Worst-case speed [m/s] of a sensed mover, in any direction, from where it was seen: the fastest
        pedestrian of Sec 4.6.2 (0.5-1.5 m/s). 0 trusts the mover to stand still.""",
        why="""faster than any mover""")
    filter_mover_error_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Safety filter: Bound [m] on the error of a sensed mover's position.""", why="""beyond any map""")
    filter_pose_error_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Safety filter: Bound [m] on the distance between the true and the estimated position (against the known map).""",
        why="""beyond any map""")
    filter_yaw_error_rad: float = param(
        0.0, unit="rad", lo=0.0, hi=math.pi,
        doc="""Safety filter: Bound [rad] on the heading error of the estimated pose.""", why="""half a turn""")
    filter_v_slip: float = param(
        0.0, lo=0.0, hi=0.9,
        doc="""Safety filter: Bound on the per-run bias of the executed linear speed [fraction of the command].""")
    filter_omega_slip: float = param(
        0.0, lo=0.0, hi=0.9,
        doc="""Safety filter: Bound on the per-run bias of the executed angular speed [fraction].""")
    filter_v_slip_sigma: float = param(
        0.0, lo=0.0, hi=10.0,
        doc="""Safety filter: Standard deviation of the per-period noise on the executed linear speed [fraction].""",
        why="""ten times the commanded speed""")
    filter_omega_slip_sigma: float = param(
        0.0, lo=0.0, hi=10.0,
        doc="""Safety filter: Standard deviation of the per-period noise on the executed angular speed [fraction].""",
        why="""as filter_v_slip_sigma""")
    filter_sigmas: float = param(
        3.0, lo=0.0, hi=100.0,
        doc="""Safety filter: How many standard deviations of the summed per-period noise the tube holds (3: 99.7 %).""",
        why="""far beyond any tail a tube needs""")
    filter_range_error_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Safety filter: Bound [m] on where a sensed obstacle square may lie off its true place (range noise, cell
        rounding); added to the static margin.""",
        why="""beyond any map""")
    filter_blind_range_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Safety filter: Range [m] (robot centre to an obstacle's edge) within which the smallest obstacles are seen;
        the manoeuvre's travel must fit in it less radius and margin. 0: no such limit.""",
        why="""beyond any robot sensor""")
    filter_rest_margin_m: float = param(
        0.005, unit="m", lo=0.0, hi=10.0,
        doc="""Safety filter: Extra clearance [m] the manoeuvre keeps where it ends (the robot stands there): a robot parked
        right on the barrier could prove no move away from it.""",
        why="""metres beyond any robot's margin""")
    filter_max_checks: int = param(
        200, lo=2, hi=100000,
        doc="""Safety filter: Most checks along one manoeuvre (sphere tracing takes long steps where the clearance is large
        and short ones near the margin); a manoeuvre that grazes the margin for longer is refused.""",
        why="""each check is one clearance look-up per sampled command""")
    filter_evade_movers: bool = param(True, doc="""Safety filter: a robot at rest whose moving commands movers block may
        take an evasive one (:func:`~core.control.safety_filter.evade`, flag 2). False: passive safety only.""")
    filter_face_away: bool = param(False, doc="""Safety filter: with filter_evade_movers, a robot at rest with no evasive
        command turns on the spot to face away from the nearest mover (off: it made the robot weave).""")
    filter_unstick_static: bool = param(False, doc="""Safety filter: a robot at rest held by the static barrier turns on
        the spot toward a heading it can drive out along (:func:`~core.control.safety_filter.unstick`, flag 2). Off:
        it stands (under the combined disturbances the EKF's pose bound does not hold, docs/robustness.md).""")
    w_speed_change: float = param(
        0.0, lo=0.0, hi=1e6,
        doc="""Weight of the speed-change penalty (Sec 4.6.2's robust-RL idea, penalising abrupt speed
        fluctuations; ours as a DWA cost term): while the robot turns (|omega_now| >= 0.05 rad/s), a sample
        turning the other way costs max(0, -sign(omega_now) omega) / omega_max, in [0, 1]: a turn reversal,
        the weaving of an oscillation, must pay for itself (a penalty on |omega - omega_now| made the
        weaving worse in our runs; one on |v - v_now| keeps a robot at rest from starting). 0 = the paper's.""",
        why="""weights are relative; 1e6 is any useful ratio""")
    latency_steps: int = param(
        0, unit="control periods", lo=0, hi=50,
        doc="""Known actuation delay [control periods] the tracker compensates: it decides from
        the pose predicted after the commands still in the pipeline, with the dynamic window around
        the last of them, so the command fits the moment it reaches the wheels. 0 = none (the paper's
        DWA).""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def filter(self) -> SafetyFilterParams:
        """The safety filter's bounds (the ``filter_*`` fields) as a :class:`SafetyFilterParams`."""
        return _filter_params(tuple(getattr(self, "filter_" + n) for n in _FILTER_FIELDS))

    def with_filter(self, bounds: SafetyFilterParams) -> "DwaParams":
        """These params with the safety filter's ``filter_*`` fields set from ``bounds``."""
        from dataclasses import replace

        return replace(self, **{"filter_" + n: getattr(bounds, n) for n in _FILTER_FIELDS})


_FILTER_FIELDS = tuple(f.name for f in fields(SafetyFilterParams))


@lru_cache(maxsize=256)
def _filter_params(values: tuple) -> SafetyFilterParams:
    return SafetyFilterParams(**dict(zip(_FILTER_FIELDS, values)))


@dataclass(frozen=True)
class DwaStep:
    """One DWA decision: the command, and every candidate for the studio to draw."""

    v_mps: float
    """Chosen linear speed [m/s] (a braking command when nothing is admissible)."""
    omega_radps: float
    """Chosen angular speed [rad/s]."""
    cost: float
    """Cost of the chosen pair (``inf`` when nothing is admissible)."""
    ok: bool
    """False when no sampled pair was admissible and the command is an emergency brake."""
    target_m: np.ndarray
    """``(2,)`` look-ahead point [m] the heading term aimed at."""
    samples: np.ndarray
    """``(S, 2)`` sampled ``[v, omega]``."""
    costs: np.ndarray
    """``(S,)`` cost per sample (``inf`` if inadmissible)."""
    admissible: np.ndarray
    """``(S,)`` bool."""
    endpoints_m: np.ndarray
    """``(S, 2)`` rollout end [m] after ``horizon_s``."""
    min_clearance_m: np.ndarray
    """``(S,)`` smallest clearance [m] over the horizon (static and moving, centre to surface)."""
    trajectory: np.ndarray
    """``(P, 3)`` ``[x, y, yaw]`` of the chosen rollout, start included (P = horizon / dt + 1)."""
    fan: np.ndarray
    """``(F, P, 2)`` rollouts of up to ``fan_size`` samples spread over the window (chosen first)."""
    fan_admissible: np.ndarray
    """``(F,)`` bool."""
    filter_stop: bool = False
    """True when the safety filter rejected every admissible sample and the command is a brake at
    the limit (``ok`` is then False)."""
    filter_flags: np.ndarray | None = None
    """``(S,)`` int8 of the safety filter: 1 passed, 0 rejected, -1 not checked (it checks in cost
    order and stops at the first pass), 2 the evasive pick; None with the filter off."""


def dynamic_window(state: RobotState, robot: RobotParams, dt_s: float) -> tuple[float, float, float, float]:
    """``(v_lo, v_hi, w_lo, w_hi)``: speeds reachable within ``dt_s`` under the limits (Sec 2.4).

    A current speed outside the limits is pulled back toward them as fast as the accelerations
    allow; the window is never empty.
    """
    dv, dw = robot.accel_mps2 * dt_s, robot.alpha_radps2 * dt_s
    v_lo = max(robot.v_min_mps, state.v_mps - dv)
    v_hi = min(robot.v_max_mps, state.v_mps + dv)
    if v_lo > v_hi:  # current speed outside [v_min, v_max]
        v_lo = v_hi = min(max(state.v_mps, robot.v_min_mps), robot.v_max_mps)
    w_lo = max(-robot.omega_max_radps, state.omega_radps - dw)
    w_hi = min(robot.omega_max_radps, state.omega_radps + dw)
    if w_lo > w_hi:
        w_lo = w_hi = min(max(state.omega_radps, -robot.omega_max_radps), robot.omega_max_radps)
    return v_lo, v_hi, w_lo, w_hi


@njit(cache=True)
def _pose_on_arc(x0, y0, th0, s, kappa):
    """Pose after arc length s (>= 0) along curvature kappa from (x0, y0, th0)."""
    phi = kappa * s
    if abs(phi) < 1e-6:
        f = 1.0 - phi * phi / 6.0
        g = phi / 2.0 - phi * phi * phi / 24.0
    else:
        f = math.sin(phi) / phi
        g = (1.0 - math.cos(phi)) / phi
    c0 = math.cos(th0)
    s0 = math.sin(th0)
    return x0 + s * (c0 * f - s0 * g), y0 + s * (s0 * f + c0 * g), th0 + phi


@njit(cache=True, inline="always")
def _arc_xy(x0, y0, c0, s0, s, phi, cphi, sphi):
    """Position after arc length s with heading change phi, given cos/sin of the start heading
    and of phi (the closed form of :func:`_pose_on_arc` without its trigonometry)."""
    if abs(phi) < 1e-4:
        f = 1.0 - phi * phi / 6.0
        g = phi / 2.0 - phi * phi * phi / 24.0
    else:
        f = sphi / phi
        g = (1.0 - cphi) / phi
    return x0 + s * (c0 * f - s0 * g), y0 + s * (s0 * f + c0 * g)


@njit(cache=True, inline="always")
def _clear_moving(px, py, t, movers, growth):
    """Clearance [m] from (px, py) at rollout time t to the known movers.

    Each mover counts twice: at its constant-velocity prediction, the disc grown by ``growth * t``
    (for turns and speed changes the prediction misses, Sec 4.6.2), and where it is now (it may
    stop at any moment; checking the whole rollout and its braking tail against it means the robot
    can always stop short of a mover that stops).
    """
    best = math.inf
    for k in range(movers.shape[0]):
        mx = movers[k, 0] + movers[k, 2] * t
        my = movers[k, 1] + movers[k, 3] * t
        d = math.sqrt((px - mx) ** 2 + (py - my) ** 2) - movers[k, 4] - growth * t
        if d < best:
            best = d
        d = math.sqrt((px - movers[k, 0]) ** 2 + (py - movers[k, 1]) ** 2) - movers[k, 4]
        if d < best:
            best = d
    return best


@njit(cache=True)
def _evaluate(x0, y0, th0, vs, ws, horizon, dt, check_ds, tail, a_brake,
              fa,
              movers, growth, path_pts, tx, ty, bar, radius, influence, v_des, v_max,
              w_head, w_clear, w_speed, w_path, path_scale,
              out_cost, out_adm, out_end, out_minc, n_w):
    n_s = vs.shape[0]
    # per omega (``n_w`` samples apart, the grid is v-major): the last (omega, n), its step's cosine
    # and sine and those of the heading at the horizon (the same for every v with that point
    # count), reused rather than recomputed (the same values)
    w_key = np.full(n_w, math.nan)
    n_key = np.full(n_w, -1, np.int64)
    w_cd = np.empty(n_w)
    w_sd = np.empty(n_w)
    w_ce = np.full(n_w, math.nan)
    w_se = np.empty(n_w)
    boxes = path_boxes(path_pts)
    near = 0
    # exact square distances only where admissibility is in doubt (the lattice's lower bound is
    # below the bar); above it the interpolated lattice is good enough for the clearance cost
    far = bar
    n_seg = path_pts.shape[0] - 1
    n_min = int(math.ceil(horizon / dt - 1e-9))
    c0 = math.cos(th0)
    s0 = math.sin(th0)
    for i in range(n_s):
        v = vs[i]
        om = ws[i]
        n = n_min
        m = int(math.ceil(v * horizon / check_ds - 1e-9))
        if m > n:
            n = m
        # poses at equal time steps: the heading change phi_k grows by a fixed step, so its cosine
        # and sine follow by rotation (one sin/cos per rollout instead of one per point)
        dphi = om * horizon / n
        slot = i % n_w
        if w_key[slot] == om and n_key[slot] == n:
            cd = w_cd[slot]
            sd = w_sd[slot]
        else:
            cd = math.cos(dphi)
            sd = math.sin(dphi)
            w_key[slot] = om
            n_key[slot] = n
            w_cd[slot] = cd
            w_sd[slot] = sd
            w_ce[slot] = math.nan
        cp = 1.0
        sp = 0.0
        minc = math.inf
        adm = True
        ex = x0
        ey = y0
        eth = th0
        # sphere tracing: clearance is 1-Lipschitz along the arc, so a point with clearance c
        # proves the next (c - level) metres stay above level; skip static queries there
        s_cost = -1.0  # up to this arc length the static clearance is >= bar + influence
        s_adm = -1.0  # ... and >= bar
        # the centre stays on the map between check points too: the arc strays from the chord
        # between two checks by at most its sagitta kappa l^2 / 8, and the distance to the map's
        # edge is concave along a chord, so each check (and the start) keeps that much inside
        slack = abs(om) * v * (horizon / n) ** 2 / 8.0 if v > 1e-12 else 0.0
        if border_distance(x0, y0, fa) < slack:
            adm = False
        for k in range(1, n + 1):
            t = horizon * k / n
            sk = v * t
            cp, sp = cp * cd - sp * sd, sp * cd + cp * sd
            phi = dphi * k
            pth = th0 + phi
            if v > 1e-12:
                px, py = _arc_xy(x0, y0, c0, s0, sk, phi, cp, sp)
            else:
                px, py = x0, y0
            if sk <= s_cost:
                c = bar + influence
            else:
                c, c_lo = static_clearance_pair(px, py, fa, far)
                bd = border_distance(px, py, fa) - slack  # the centre must stay on the map
                if bd < 0.0:
                    c = 0.0
                s_cost = sk + min(c_lo - bar - influence, bd)
                s_adm = sk + min(c_lo - bar, bd)
            c = clear_moving_below(px, py, t, movers, growth, c)  # min(c, _clear_moving(...))
            if c < minc:
                minc = c
            if c < bar:
                adm = False
                break
            ex = px
            ey = py
            eth = pth
        if not adm:
            # still report where the rollout would end, for drawing
            if v > 1e-12:
                ex, ey, eth = _pose_on_arc(x0, y0, th0, v * horizon, om / v)
            else:
                ex, ey, eth = x0, y0, th0 + om * horizon
        elif tail and v > 1e-12:
            L = v * v / (2.0 * a_brake)
            nt = max(1, int(math.ceil(L / check_ds - 1e-9)))  # >= 1 even for a creeping v (L ~ 0)
            kappa = om / v
            slack_t = abs(kappa) * (L / nt) ** 2 / 8.0
            if border_distance(ex, ey, fa) < slack_t:
                adm = False
            if w_ce[slot] != w_ce[slot]:  # eth = th0 + n dphi: known for this slot's key once computed
                w_ce[slot] = math.cos(eth)
                w_se[slot] = math.sin(eth)
            ce = w_ce[slot]
            se = w_se[slot]
            dphi = kappa * L / nt
            cd = math.cos(dphi)
            sd = math.sin(dphi)
            cp = 1.0
            sp = 0.0
            for j in range(1, nt + 1):
                sj = L * j / nt
                disc = v * v - 2.0 * a_brake * sj
                if disc < 0.0:
                    disc = 0.0
                tj = (v - math.sqrt(disc)) / a_brake
                cp, sp = cp * cd - sp * sd, sp * cd + cp * sd
                px, py = _arc_xy(ex, ey, ce, se, sj, dphi * j, cp, sp)
                sk = v * horizon + sj
                if sk <= s_adm:
                    c = bar
                else:
                    c, c_lo = static_clearance_pair(px, py, fa, far)
                    bd = border_distance(px, py, fa) - max(slack, slack_t)
                    if bd < 0.0:
                        c = 0.0
                    s_adm = sk + min(c_lo - bar, bd)
                c = clear_moving_below(px, py, horizon + tj, movers, growth, c)
                if c < bar:
                    adm = False
                    break
        out_end[i, 0] = ex
        out_end[i, 1] = ey
        out_end[i, 2] = eth
        out_minc[i] = minc
        out_adm[i] = adm
        if not adm:
            out_cost[i] = math.inf
            continue
        # heading to the look-ahead point, from the rollout's end
        dxt = tx - ex
        dyt = ty - ey
        if dxt * dxt + dyt * dyt < 1e-12:
            dxt = tx - x0
            dyt = ty - y0
        err = math.atan2(dyt, dxt) - eth
        err = (err + math.pi) % (2.0 * math.pi) - math.pi
        c_head = abs(err) / math.pi
        # clearance over the horizon
        c_clear = 1.0 - (minc - bar) / influence
        if c_clear < 0.0:
            c_clear = 0.0
        # speed
        c_speed = abs(v_des - v) / v_max
        # distance from the end to the path window
        if n_seg < 1:
            best = math.sqrt((ex - path_pts[0, 0]) ** 2 + (ey - path_pts[0, 1]) ** 2)
        else:  # the smallest over the segments, the last sample's nearest first
            best, near = path_distance2(ex, ey, path_pts, boxes, near)
        c_path = math.sqrt(best) / path_scale
        out_cost[i] = w_head * c_head + w_clear * c_clear + w_speed * c_speed + w_path * c_path


@njit(cache=True)
def _first_visible(x0, y0, cand, fa, bar, step):
    """Index of the first candidate point reachable in a straight line keeping ``bar`` clearance
    (static map only); -1 if none."""
    for k in range(cand.shape[0]):
        dx = cand[k, 0] - x0
        dy = cand[k, 1] - y0
        L = math.sqrt(dx * dx + dy * dy)
        n = int(math.ceil(L / step)) if L > 0 else 0
        ok = True
        for j in range(1, n + 1):
            u = j / n
            c = static_clearance(x0 + u * dx, y0 + u * dy, fa, bar)
            if c < bar:
                ok = False
                break
        if ok:
            return k
    return -1


@njit(cache=True)
def _free_lengths(x0, y0, headings, l_max, step, fa, movers, bar):
    """For each heading, how far [m] (up to l_max) a straight drive keeps ``bar`` from the static
    map and from the movers where they are now."""
    out = np.empty(headings.shape[0])
    n = int(math.ceil(l_max / step))
    for k in range(headings.shape[0]):
        c = math.cos(headings[k])
        sn = math.sin(headings[k])
        free = l_max
        for j in range(1, n + 1):
            d = l_max * j / n
            px = x0 + d * c
            py = y0 + d * sn
            cl = static_clearance(px, py, fa, bar)
            for m in range(movers.shape[0]):
                cm = math.sqrt((px - movers[m, 0]) ** 2 + (py - movers[m, 1]) ** 2) - movers[m, 4]
                if cm < cl:
                    cl = cm
            if cl < bar:
                free = l_max * (j - 1) / n
                break
        out[k] = free
    return out


@njit(cache=True)
def _rollouts(x0, y0, th0, vs, ws, times):
    """``(K, T, 3)`` closed-form poses of K constant commands at T times."""
    out = np.empty((vs.shape[0], times.shape[0], 3))
    for i in range(vs.shape[0]):
        for k in range(times.shape[0]):
            if vs[i] > 1e-12:
                px, py, pth = _pose_on_arc(x0, y0, th0, vs[i] * times[k], ws[i] / vs[i])
            else:
                px, py, pth = x0, y0, th0 + ws[i] * times[k]
            out[i, k, 0] = px
            out[i, k, 1] = py
            out[i, k, 2] = pth
    return out


@lru_cache(maxsize=64)
def _unit(n: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n) if n > 1 else np.array([0.5])
    u.setflags(write=False)
    return u


@lru_cache(maxsize=64)
def _far_to_near(k: int) -> np.ndarray:
    """``1 - arange(k) / k``: the look-ahead candidates' fractions of the look-ahead, far to near."""
    u = 1.0 - np.arange(k) / k
    u.setflags(write=False)
    return u


@lru_cache(maxsize=64)
def _sample_units(n_v: int, n_omega: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_unit` of each axis repeated over the ``n_v x n_omega`` sample grid (v-major)."""
    uv = np.repeat(_unit(n_v), n_omega)
    uw = np.tile(_unit(n_omega), n_v)
    uv.setflags(write=False)
    uw.setflags(write=False)
    return uv, uw


@lru_cache(maxsize=64)
def _fan_pick(n_s: int, k: int) -> np.ndarray:
    out = np.unique(np.linspace(0, n_s - 1, k).round().astype(np.int64))
    out.setflags(write=False)
    return out


def _as_obstacles(obstacles) -> np.ndarray:
    if obstacles is None:
        return np.zeros((0, 5))
    o = np.asarray(obstacles, dtype=np.float64)
    if o.size == 0:
        return np.zeros((0, 5))
    if o.ndim != 2 or o.shape[1] != 5:
        raise ValueError(f"obstacles must be a (K, 5) array [x_m, y_m, vx_mps, vy_mps, radius_m], got shape {o.shape}")
    o = np.ascontiguousarray(o)
    bad = obstacles_bad(o)
    if bad == 1:
        raise ValueError("obstacles must be finite")
    if bad == 2:
        raise ValueError("obstacle radius_m must be >= 0")
    return o


def desired_speed(remaining_m: float, *, params: DwaParams, robot: RobotParams) -> float:
    """Speed [m/s] the speed term aims at: v_max, falling near the end of the path to stop there."""
    return min(robot.v_max_mps, math.sqrt(max(0.0, 2.0 * params.goal_slowdown * robot.accel_mps2 * remaining_m)))


def rollout_reach_m(*, params: DwaParams, robot: RobotParams) -> float:
    """Farthest [m] a rollout gets from the robot: the horizon at top speed, then the braking tail."""
    v = robot.v_max_mps
    return v * params.horizon_s + (v * v / (2.0 * robot.accel_mps2) if params.braking_tail else 0.0) + params.check_step_m


MAX_ROLLOUT_POINTS = 5_000_000
"""Most rollout check points of one DWA decision (``n_v * n_omega`` rollouts, each checked every
``dt_s`` and every ``check_step_m`` over the horizon and the braking tail): the defaults need about
13 000; 5 million is a second or two per decision, and a run makes thousands of decisions."""


def rollout_points(*, params: DwaParams, robot: RobotParams) -> int:
    """Upper bound on the check points of one decision (see :data:`MAX_ROLLOUT_POINTS`)."""
    steps = max(math.ceil(params.horizon_s / params.dt_s - 1e-9),
                math.ceil(robot.v_max_mps * params.horizon_s / params.check_step_m - 1e-9))
    if params.braking_tail:
        steps += max(1, math.ceil(robot.v_max_mps**2 / (2.0 * robot.accel_mps2) / params.check_step_m - 1e-9))
    return int(params.n_v * params.n_omega * steps)


def check_rollout_budget(*, params: DwaParams, robot: RobotParams) -> None:
    """ValueError naming the DWA fields when one decision would check more than
    :data:`MAX_ROLLOUT_POINTS` points (before a run starts rather than hours into it)."""
    n = rollout_points(params=params, robot=robot)
    if n > MAX_ROLLOUT_POINTS:
        raise ValueError(
            f"DwaParams: n_v * n_omega = {params.n_v * params.n_omega} rollouts of horizon_s = {params.horizon_s:g} s "
            f"checked every dt_s = {params.dt_s:g} s and every check_step_m = {params.check_step_m:g} m (v_max "
            f"{robot.v_max_mps:g} m/s{', with the braking tail' if params.braking_tail else ''}) are {n:,} check points "
            f"per decision, more than the cap of {MAX_ROLLOUT_POINTS:,}; use a shorter horizon_s or a larger "
            f"check_step_m, dt_s, or fewer samples")


def exact_clearance_needed_m(*, params: DwaParams, robot: RobotParams) -> float:
    """Static clearance [m] up to which the DWA's decisions read exact values: the safety bar
    follows the current clearance up to radius + 1.5 safety margins (:func:`safety_bar`) and the
    clearance cost reaches 0 at bar + ``clearance_influence_m``."""
    return robot.inscribed_radius_m + 1.5 * params.safety_margin_m + params.clearance_influence_m


def safety_bar(c_now: float, *, params: DwaParams, robot: RobotParams, c_static: float | None = None) -> float:
    """Clearance [m] every point of an admissible rollout keeps, given the current clearance.

    ``radius + safety_margin`` normally; ``c_now - safety_margin / 2`` when that is lower, floored
    at ``radius + hard_margin``. So each step may give up half a margin of clearance near an
    obstacle, never more, and never the hard margin; a robot already inside that floor from the static
    map (``c_static``, the static part of ``c_now``; None: all of it) may come no closer than
    ``c_static - INSIDE_SLACK_M`` (so it can get out).
    """
    floor = robot.radius_m + params.hard_margin_m
    bar = max(floor, min(robot.radius_m + params.safety_margin_m, c_now - 0.5 * params.safety_margin_m))
    cs = c_now if c_static is None else c_static  # a mover walking through the robot lowers nothing
    return min(bar, cs - INSIDE_SLACK_M) if cs < floor - 1e-9 else bar


def visible_target(path: TrackPath, xy_m: np.ndarray, progress_s: float, lookahead_m: float,
                   clearance: ClearanceField, *, bar: float) -> tuple[np.ndarray, float]:
    """The look-ahead point: the furthest path point within ``lookahead_m`` ahead of ``progress_s``
    that the robot could reach in a straight line keeping ``bar`` from the static map.

    A plain look-ahead at a fixed distance cuts corners: around a pillar it lies behind the
    corner, the heading term pulls the robot into the corner, the clearance term holds it back and
    the best velocity is 0 (the trap of PythonRobotics issue #379). ``(point, s)``; the plain
    look-ahead point when no candidate is visible.
    """
    step = max(0.5 * clearance.grid.resolution, 0.05)
    k = int(min(40, max(2, math.ceil(lookahead_m / step))))
    s_c = progress_s + lookahead_m * _far_to_near(k)
    cand = np.ascontiguousarray(path.points_at(s_c))
    if not clearance.complete:
        box = np.vstack([cand, np.asarray(xy_m, dtype=np.float64).reshape(1, 2)])
        clearance.ensure_box(box.min(axis=0), box.max(axis=0))
    i = _first_visible(float(xy_m[0]), float(xy_m[1]), cand, clearance.kernel_args(), float(bar), step)
    if i < 0:
        return cand[0], float(s_c[0])
    return cand[i], float(s_c[i])


def dwa_step(
    state: RobotState,
    path_m: np.ndarray | TrackPath,
    obstacles: np.ndarray | None = None,
    *,
    params: DwaParams = DwaParams(),
    robot: RobotParams = RobotParams(),
    clearance: ClearanceField | GridMap,
    progress_s: float | None = None,
    lookahead_m: float | None = None,
    filter_context: FilterContext | None = None,
) -> DwaStep:
    """One DWA control step (Sec 2.4): sample the dynamic window, roll out, score, pick the cheapest.

    ``obstacles`` are the known moving obstacles, ``(K, 5)`` ``[x, y, vx, vy, radius]`` (predicted
    at constant velocity). ``clearance`` is the known static map (a :class:`ClearanceField`, or a
    GridMap whose cached field is used). ``progress_s`` is the robot's arc length along the path
    (projected here when None); ``lookahead_m`` overrides ``params.lookahead_m`` (recovery).
    ``filter_context`` tells the safety filter (``params.safety_filter``) about the commands still on
    their way to the wheels when ``state`` is a prediction (:func:`~core.control.safety_filter.pending_context`).
    """
    if not isinstance(state, RobotState):
        raise ValueError(f"state must be a RobotState, got {type(state).__name__}")
    check_rollout_budget(params=params, robot=robot)
    need = exact_clearance_needed_m(params=params, robot=robot)
    if isinstance(clearance, GridMap):
        clearance = clearance_field(clearance, exact_m=max(EXACT_M, need))
    if not isinstance(clearance, ClearanceField):
        raise ValueError(f"clearance must be a ClearanceField or GridMap, got {type(clearance).__name__}")
    if clearance.exact_m < need:
        raise ValueError(f"the clearance field is exact up to {clearance.exact_m:g} m but this DWA reads clearances up "
                         f"to {need:g} m (radius + 1.5 safety margins + clearance influence): build it with "
                         f"clearance_field(grid, exact_m={need:g})")
    path = TrackPath.from_points(path_m)
    movers = _as_obstacles(obstacles)
    body = robot  # a rectangle: the centre checks below run with its inscribed disc, the polygon decides
    if robot.footprint is not None:
        from . import footprint_check as fpc

        robot = fpc.stand_in(body)
    la = params.lookahead_m if lookahead_m is None else check_number("lookahead_m", lookahead_m, lo=0.0, lo_open=True, unit="m")
    xy = np.array([state.x_m, state.y_m])
    if progress_s is None:
        progress_s, _ = path.project(xy)
    # the tiles every query below reads: the rollouts (horizon and braking tail) around the robot,
    # for a rectangle the body's discs along them (core.control.footprint_bounds)
    body_m = body.circumscribed_radius_m if body is not robot else 0.0
    clearance.ensure_disc(xy, rollout_reach_m(params=params, robot=robot) + body_m)
    fa = clearance.kernel_args()

    # the safety bar: radius + margin, lowered toward the current clearance when already inside it
    c_static = static_clearance(state.x_m, state.y_m, fa, math.inf)
    c_now = min(c_static, _clear_moving(state.x_m, state.y_m, 0.0, movers, 0.0))
    if body is not robot:  # the polygon's own clearance, as the inscribed disc's centre would have it
        c_now = min(c_now, fpc.polygon_now(body, state.x_m, state.y_m, state.yaw_rad, fa, movers) + robot.radius_m)
    bar = safety_bar(c_now, params=params, robot=robot, c_static=c_static)
    if params.safety_filter:
        # keep the DWA's rollouts a little above the filter's static barrier: a robot the DWA parks
        # right on that barrier could not prove any move (the filter's checks need a margin to step)
        fp = params.filter
        pe = fp.pose_error_m if filter_context is None or filter_context.pose_error_m is None \
            else float(filter_context.pose_error_m)
        need_f = robot.radius_m + fp.margin_m + fp.range_error_m + pe + FILTER_BUFFER_M
        bar = max(bar, min(need_f, c_now - 0.5 * params.safety_margin_m))

    target, s_target = visible_target(path, xy, progress_s, la, clearance, bar=min(bar, c_static))
    fa = clearance.kernel_args()  # visible_target may have built tiles (the pool can move)
    # the path near where the rollouts end (within v_max * horizon of the robot), for the distance term
    reach = robot.v_max_mps * params.horizon_s + 1.0
    window = path.window(progress_s - 1.0, progress_s + reach)
    if len(window) > 17:  # a finely sampled curve: keep ~16 segments
        stride = int(math.ceil((len(window) - 1) / 16))
        window = np.vstack([window[:-1:stride], window[-1:]])
    window = np.ascontiguousarray(window)
    to_goal = path.goal_m - xy
    remaining = max(path.length_m - progress_s, float(np.hypot(to_goal[0], to_goal[1])))
    v_des = desired_speed(remaining, params=params, robot=robot)

    v_lo, v_hi, w_lo, w_hi = dynamic_window(state, robot, params.dt_s)
    uv, uw = _sample_units(params.n_v, params.n_omega)  # the v x omega grid, v-major
    vs = v_lo + (v_hi - v_lo) * uv if params.n_v > 1 else np.full(params.n_omega, v_hi)
    ws = w_lo + (w_hi - w_lo) * uw
    n_s = len(vs)

    cost = np.empty(n_s)
    adm = np.empty(n_s, dtype=np.bool_)
    end = np.empty((n_s, 3))
    minc = np.empty(n_s)
    _evaluate(state.x_m, state.y_m, state.yaw_rad, vs, ws, params.horizon_s, params.dt_s, params.check_step_m,
              params.braking_tail, robot.accel_mps2, fa, movers, params.mover_growth_mps, window, float(target[0]), float(target[1]),
              bar, robot.radius_m, params.clearance_influence_m, v_des, robot.v_max_mps,
              params.w_heading, params.w_clearance, params.w_speed, params.w_path, params.path_distance_scale_m,
              cost, adm, end, minc, max(1, params.n_omega))
    if params.w_speed_change > 0.0 and abs(state.omega_radps) >= 0.05:
        # a turn the other way than the robot turns now costs in proportion to how hard it turns
        pen = np.maximum(-math.copysign(1.0, state.omega_radps) * ws, 0.0) / robot.omega_max_radps
        cost = cost + params.w_speed_change * pen

    flags = None
    filter_stop = False
    best = -1
    if adm.any() and body is not robot:  # the polygon decides, cheapest first (core.control.footprint_check)
        best, flags, filter_stop = fpc.decide(adm, cost, vs, ws, state=state, robot=body, params=params, fa=fa,
                                              movers=movers, bar=bar - robot.radius_m, ctx=filter_context)
    elif params.safety_filter and body is robot:  # (evasive commands are checked for the disc only)
        order, no_nan = cost_order(cost, adm)
        if not no_nan:
            cand = np.flatnonzero(adm)
            order = cand[np.argsort(cost[cand], kind="stable")]
        best, flags = filter_pick(order, adm, vs, ws, state=state, dt=params.dt_s,
                                  robot=robot, fa=fa, movers=movers, params=fp, ctx=filter_context,
                                  target=target, wants_to_move=v_des > 1e-9 and v_lo <= 1e-9)
        filter_stop = best < 0 and bool(adm.any())
    elif adm.any():
        best = int(np.argmin(cost))
    if best >= 0:
        v_cmd, w_cmd, ok, best_cost = float(vs[best]), float(ws[best]), True, float(cost[best])
    else:  # emergency brake along the current curvature
        best = -1
        v_cmd = v_lo
        w_cmd = state.omega_radps * (v_cmd / state.v_mps) if state.v_mps > 1e-9 else min(max(0.0, w_lo), w_hi)
        w_cmd = min(max(w_cmd, w_lo), w_hi)
        ok, best_cost = False, math.inf

    n_pts = int(math.ceil(params.horizon_s / params.dt_s - 1e-9))
    times = params.horizon_s * _unit(n_pts + 1)
    # the chosen rollout, then the fan: the chosen sample first and an even spread over the window
    k = min(params.fan_size, n_s)
    pick = _fan_pick(n_s, k) if k > 0 else np.zeros(0, np.int64)
    if best >= 0 and k > 0:
        pick = np.concatenate([[best], pick[pick != best]])[:k]
    roll = _rollouts(state.x_m, state.y_m, state.yaw_rad, np.concatenate([[v_cmd], vs[pick]]),
                     np.concatenate([[w_cmd], ws[pick]]), times)
    traj = roll[0]
    fan = roll[1:, :, :2]
    fan_adm = adm[pick]
    return DwaStep(
        v_mps=v_cmd, omega_radps=w_cmd, cost=best_cost, ok=ok, target_m=target,
        samples=np.stack([vs, ws], axis=1), costs=cost, admissible=adm, endpoints_m=end[:, :2],
        min_clearance_m=minc, trajectory=traj, fan=fan, fan_admissible=fan_adm, filter_stop=filter_stop,
        filter_flags=flags,
    )
