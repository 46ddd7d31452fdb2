"""Tracking a global path with the DWA, with stuck detection and staged recovery (ours; the paper's
DWA has none).

Progress is the arc length of the robot's projection on the path; less than
``RecoveryParams.stuck_progress_m`` over ``stuck_window_s`` is "stuck". Recovery is tried in stages
(:data:`~core.control.dwa.RECOVERY_STAGES`): escape along a free straight line toward the
look-ahead point, push the look-ahead further along the path, ask the caller to re-plan; a later
resumption of progress is "recovered". This is the failure PythonRobotics' DWA leaves to its users
(its issue #379: the robot faces the goal, an obstacle sits in front, the best velocity is 0 for ever).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..clearance.field import ClearanceField, static_clearance
from .dwa import (
    RECOVERY_STAGES,
    DwaParams,
    DwaStep,
    RecoveryParams,
    _as_obstacles,
    _clear_moving,
    _free_lengths,
    check_rollout_budget,
    dwa_step,
    dynamic_window,
    safety_bar,
)
from .path import TrackPath
from .robot import RobotParams, RobotState, arc_step, wrap_angle
from .safety_filter import FilterContext, pending_context

__all__ = ["TrackerOutput", "DwaTracker"]


@dataclass(frozen=True)
class TrackerOutput:
    """What one tracker step decided."""

    v_mps: float
    omega_radps: float
    mode: str
    """One of "dwa"; in recovery "rotate" (turning in place), "escape" (DWA toward the escape
    point), "lookahead" (DWA with a pushed look-ahead); "stopped" after giving up."""
    dwa: DwaStep | None
    """The DWA decision (None while rotating in place)."""
    events: tuple[tuple[str, str], ...]
    """``(kind, detail)`` pairs: "stuck", "recovered", "give_up"."""
    replan: bool
    """True when the tracker asks its caller to re-plan the global path from here."""
    progress_s: float
    """Arc length [m] of the robot's projection on the path."""
    at_brake_limit: bool = False
    """True when the command's linear speed is the lowest the dynamic window allows (braking as
    hard as the robot can, or standing still): a mover that strikes the robot then is not the
    robot's fault (:data:`core.control.simulate.CONTACT_CLASSES`)."""


class DwaTracker:
    """Follows one global path with :func:`dwa_step`, watches progress, and recovers when stuck.

    Stateful (progress history, recovery stage); the simulator owns one per run. Call
    :meth:`set_path` after a re-plan.
    """

    def __init__(self, path_m, *, params: DwaParams = DwaParams(), robot: RobotParams = RobotParams(),
                 recovery: RecoveryParams = RecoveryParams()) -> None:
        check_rollout_budget(params=params, robot=robot)  # refuse a decision that would never end, up front
        self.params, self.robot, self.recovery = params, robot, recovery
        self.n_stuck = 0
        self.n_recovered = 0
        self.gave_up = False
        self._stage_i = 0
        self._incident = 0  # stuck events since the last recovery
        self._stuck_at: float | None = None
        self._stuck_s = 0.0
        self._escape_yaw = 0.0
        self._rotate_sign = 0.0  # a rectangle turning the long way round (+1 / -1), 0: the short way
        self._escape_to: np.ndarray | None = None
        self._pending: list[tuple[float, float]] = [(0.0, 0.0)] * params.latency_steps  # issued, not applied yet
        self._ctx: FilterContext | None = None
        self.pose_error_m: float | None = None
        """Pose error bound [m] for the safety filter at the next step (a state estimator sets it from
        its covariance); None: the filter's ``pose_error_m``."""
        self.yaw_error_rad: float | None = None
        """Heading error bound [rad] likewise; None: the filter's ``yaw_error_rad``."""
        self.set_path(path_m, t_s=0.0)

    def set_path(self, path_m, *, t_s: float, state: RobotState | None = None) -> None:
        """Track a new global path from time ``t_s`` (resets the progress history)."""
        self.path = TrackPath.from_points(path_m)
        self.progress_s = 0.0
        if state is not None:
            self.progress_s, _ = self.path.project(state.xy)
        self._hist: list[tuple[float, float]] = [(t_s, self.progress_s)]
        self._mode = "dwa"
        self._mode_until = math.inf
        self._stuck_s = self.progress_s  # "recovered" is measured on the new path

    def _update_progress(self, xy: np.ndarray) -> None:
        # monotone-ish projection: search a window around the last progress so loops do not jump
        reach = self.params.lookahead_m * self.recovery.lookahead_gain + 2.0
        s, _ = self.path.project(xy, s_from=self.progress_s - 1.0, s_to=self.progress_s + reach)
        self.progress_s = max(s, self.progress_s - 1.0)

    def step(self, t_s: float, state: RobotState, obstacles, clearance: ClearanceField) -> TrackerOutput:
        """Decide the command at time ``t_s`` (with ``params.latency_steps``: for the pose predicted
        when it will be applied)."""
        self._ctx = None
        if not self._pending:
            if self.pose_error_m is not None or self.yaw_error_rad is not None:
                self._ctx = FilterContext(pose_error_m=self.pose_error_m, yaw_error_rad=self.yaw_error_rad)
            return self._flag(self._step(t_s, state, obstacles, clearance), state)
        if self.params.safety_filter:
            self._ctx = pending_context(self._pending, dt=self.params.dt_s, params=self.params.filter,
                                        movers_now=_as_obstacles(obstacles), pose_error_m=self.pose_error_m,
                                        yaw_error_rad=self.yaw_error_rad)
        pred = state
        for v, w in self._pending:  # the commands still on their way to the wheels
            pred = arc_step(pred, v, w, self.params.dt_s)
        movers = _as_obstacles(obstacles)
        if len(movers):  # the movers, as far ahead at constant velocity
            movers = movers.copy()
            movers[:, :2] += movers[:, 2:4] * (len(self._pending) * self.params.dt_s)
        out = self._flag(self._step(t_s, pred, movers, clearance), pred)
        self._pending = self._pending[1:] + [(out.v_mps, out.omega_radps)]
        return out

    def _flag(self, out: TrackerOutput, window_state: RobotState) -> TrackerOutput:
        """``out`` with :attr:`TrackerOutput.at_brake_limit` set (the window around ``window_state``)."""
        v_lo = dynamic_window(window_state, self.robot, self.params.dt_s)[0]
        if out.v_mps <= v_lo + 1e-9:
            from dataclasses import replace

            return replace(out, at_brake_limit=True)
        return out

    def _step(self, t_s: float, state: RobotState, obstacles, clearance: ClearanceField) -> TrackerOutput:
        rp, events, replan = self.recovery, [], False
        self._update_progress(state.xy)
        self._hist.append((t_s, self.progress_s))
        while len(self._hist) > 2 and self._hist[1][0] <= t_s - rp.stuck_window_s:
            self._hist.pop(0)
        remaining = self.path.length_m - self.progress_s

        # recovered: progress resumed after a stuck event
        if self._stuck_at is not None and self.progress_s - self._stuck_s >= rp.stuck_progress_m:
            events.append(("recovered", f"progress {self.progress_s - self._stuck_s:.2f} m after stuck at "
                                        f"t={self._stuck_at:.1f} s"))
            self.n_recovered += 1
            self._stuck_at = None
            self._stage_i = 0
            self._incident = 0
        # stuck: too little progress over a full window
        t0, s0 = self._hist[0]
        if (not self.gave_up and t_s - t0 >= rp.stuck_window_s - 1e-9 and self.progress_s - s0 < rp.stuck_progress_m
                and remaining > rp.stuck_progress_m and self._mode == "dwa"):
            self.n_stuck += 1
            self._incident += 1
            if self._incident > rp.max_recoveries:
                self.gave_up = True
                events.append(("give_up", f"no progress after {rp.max_recoveries} recoveries"))
            else:
                stage = RECOVERY_STAGES[self._stage_i % len(RECOVERY_STAGES)]
                self._stage_i += 1
                events.append(("stuck", f"progress {self.progress_s - s0:.2f} m in {t_s - t0:.1f} s; trying {stage}"))
                if self._stuck_at is None:
                    self._stuck_at, self._stuck_s = t_s, self.progress_s
                if stage == "escape":
                    self._plan_escape(state, obstacles, clearance)
                    self._mode, self._mode_until = "rotate", t_s + rp.rotate_timeout_s
                    self._rotate_sign = 0.0
                elif stage == "lookahead":
                    self._mode, self._mode_until = "lookahead", t_s + rp.lookahead_boost_s
                else:
                    replan = True
            self._hist = [(t_s, self.progress_s)]

        if self.gave_up:
            v_lo, _, w_lo, w_hi = dynamic_window(state, self.robot, self.params.dt_s)
            return TrackerOutput(v_lo, min(max(0.0, w_lo), w_hi), "stopped", None, tuple(events), replan,
                                 self.progress_s)
        if self._mode != "dwa" and t_s >= self._mode_until:
            self._mode = "dwa"
            self._hist = [(t_s, self.progress_s)]

        if self._mode == "rotate":
            err = float(wrap_angle(self._escape_yaw - state.yaw_rad))
            if self._rotate_sign and err * self._rotate_sign < 0.0 and abs(err) >= rp.rotate_tolerance_rad:
                err += math.copysign(2.0 * math.pi, self._rotate_sign)  # what is left the long way round
            v_lo, _, w_lo, w_hi = dynamic_window(state, self.robot, self.params.dt_s)
            if abs(err) < rp.rotate_tolerance_rad and state.v_mps <= 1e-9:
                if self._escape_to is not None:
                    self._mode, self._mode_until = "escape", t_s + rp.escape_timeout_s
                else:
                    self._mode = "dwa"
                    self._hist = [(t_s, self.progress_s)]
            else:
                # turn toward the escape heading, slowing so as to stop at err = 0
                w_want = math.copysign(min(self.robot.omega_max_radps,
                                           math.sqrt(2.0 * self.robot.alpha_radps2 * abs(err))), err)
                if abs(err) < rp.rotate_tolerance_rad:
                    w_want = 0.0
                if w_want != 0.0 and self.robot.footprint is not None:
                    from .footprint_check import polygon_step_m, rotation_clear

                    # a rectangle sweeps its corners round as it turns: turn only where the polygon stays clear
                    clearance.ensure_disc(state.xy, self.robot.circumscribed_radius_m + 1.0)

                    def clear(w: float) -> bool:
                        return rotation_clear(self.robot, state.x_m, state.y_m, state.yaw_rad, min(max(w, w_lo), w_hi),
                                              self.params.dt_s, clearance.kernel_args(), _as_obstacles(obstacles),
                                              margin_m=self.params.hard_margin_m, step_m=polygon_step_m(self.params))

                    if not clear(w_want):
                        # the short way round is blocked: the long way, if that is clear (only once
                        # the robot stands: a turn in place)
                        err_long = err - math.copysign(2.0 * math.pi, err)
                        w_long = math.copysign(min(self.robot.omega_max_radps,
                                                   math.sqrt(2.0 * self.robot.alpha_radps2 * abs(err_long))), err_long)
                        if not self._rotate_sign and state.v_mps <= 1e-9 and clear(w_long):
                            self._rotate_sign, w_want = math.copysign(1.0, err_long), w_long
                        else:
                            w_want = 0.0
                            self._mode = "dwa"
                            self._rotate_sign = 0.0
                return TrackerOutput(v_lo, min(max(w_want, w_lo), w_hi), "rotate", None, tuple(events), replan,
                                     self.progress_s)
        if self._mode == "escape":
            assert self._escape_to is not None
            if float(np.hypot(*(self._escape_to - state.xy))) < 0.1:
                self._mode = "dwa"
                self._hist = [(t_s, self.progress_s)]
            else:
                seg = np.vstack([state.xy, self._escape_to])
                d = dwa_step(state, seg, obstacles, params=self.params, robot=self.robot, clearance=clearance,
                             progress_s=0.0, lookahead_m=float(np.hypot(*(seg[1] - seg[0]))),
                             filter_context=self._ctx)
                return TrackerOutput(d.v_mps, d.omega_radps, "escape", d, tuple(events), replan, self.progress_s)
        la = self.params.lookahead_m * (rp.lookahead_gain if self._mode == "lookahead" else 1.0)
        d = dwa_step(state, self.path, obstacles, params=self.params, robot=self.robot, clearance=clearance,
                     progress_s=self.progress_s, lookahead_m=la, filter_context=self._ctx)
        return TrackerOutput(d.v_mps, d.omega_radps, self._mode, d, tuple(events), replan, self.progress_s)

    def _plan_escape(self, state: RobotState, obstacles, clearance: ClearanceField) -> None:
        """Pick the escape: the free straight line whose end is nearest the look-ahead point."""
        rp = self.recovery
        movers = _as_obstacles(obstacles)
        target = self.path.point_at(self.progress_s + self.params.lookahead_m)
        clearance.ensure_disc(state.xy, rp.escape_m + self.params.check_step_m)
        fa = clearance.kernel_args()
        c_s = static_clearance(state.x_m, state.y_m, fa, math.inf)
        c_now = min(c_s, _clear_moving(state.x_m, state.y_m, 0.0, movers, 0.0))
        bar = safety_bar(c_now, params=self.params, robot=self.robot, c_static=c_s)
        headings = state.yaw_rad + np.linspace(-math.pi, math.pi, 36, endpoint=False)
        free = _free_lengths(state.x_m, state.y_m, headings, rp.escape_m, self.params.check_step_m, fa,
                             movers, bar)
        ends = state.xy + free[:, None] * np.stack([np.cos(headings), np.sin(headings)], axis=1)
        score = np.hypot(*(ends - target).T) + 0.1 * np.abs(wrap_angle(headings - state.yaw_rad))
        score[free < rp.escape_min_m] = np.inf
        if np.isfinite(score).any():
            k = int(np.argmin(score))
            self._escape_yaw, self._escape_to = float(headings[k]), ends[k]
        else:  # boxed in: just face the look-ahead point
            self._escape_yaw = math.atan2(target[1] - state.y_m, target[0] - state.x_m)
            self._escape_to = None
