"""Differential-drive robot: state, limits and the motion model of Eq 16-17 (paper Sec 2.4).

The paper moves the robot with linear speed ``v`` along its heading and turns it with angular speed
``omega`` about z, and advances the state by the Euler update of Eq 17 over a short interval
``dt``::

    x_{t+1}     = x_t + v dt cos(theta_t)
    y_{t+1}     = y_t + v dt sin(theta_t)
    theta_{t+1} = theta_t + omega dt

:func:`euler_step` is exactly that. For a constant ``(v, omega)`` the motion has a closed form, an
arc of radius ``v / omega`` (:func:`arc_step`); Eq 17 converges to it as ``dt -> 0`` (first order),
and the DWA rollouts and the simulator use the closed form so that a 0.1 s control period is not a
source of error (docs/paper-notes.md, "Eq 16-17 kinematics").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import check_number
from ..robot import RobotParams  # noqa: F401  (re-exported: RobotParams lives in core.robot)

__all__ = ["RobotParams", "RobotState", "euler_step", "arc_step", "arc_rollout", "euler_rollout", "wrap_angle"]


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class RobotState:
    """Pose and velocity of the robot in the map frame."""

    x_m: float
    """Position x [m], map frame."""
    y_m: float
    """Position y [m], map frame."""
    yaw_rad: float
    """Heading theta [rad] from +x, counter-clockwise."""
    v_mps: float = 0.0
    """Linear speed [m/s]."""
    omega_radps: float = 0.0
    """Angular speed [rad/s], counter-clockwise positive."""

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "yaw_rad", "v_mps", "omega_radps"):
            object.__setattr__(self, name, check_number(f"RobotState.{name}", getattr(self, name)))

    @property
    def xy(self) -> np.ndarray:
        """Position ``(2,)`` [m]."""
        return np.array([self.x_m, self.y_m])

    def as_array(self) -> np.ndarray:
        """``[x, y, yaw, v, omega]``."""
        return np.array([self.x_m, self.y_m, self.yaw_rad, self.v_mps, self.omega_radps])


def euler_step(state: RobotState, v_mps: float, omega_radps: float, dt_s: float) -> RobotState:
    """Eq 17: one Euler step with heading theta_t (the old heading) for the translation.

    The commanded ``(v, omega)`` becomes the new state's velocity.
    """
    dt = check_number("dt_s", dt_s, lo=0.0, lo_open=True, unit="s")
    th = state.yaw_rad
    return RobotState(
        state.x_m + v_mps * dt * math.cos(th),
        state.y_m + v_mps * dt * math.sin(th),
        float(wrap_angle(th + omega_radps * dt)),
        v_mps,
        omega_radps,
    )


def arc_step(state: RobotState, v_mps: float, omega_radps: float, dt_s: float) -> RobotState:
    """Exact motion for constant ``(v, omega)`` over ``dt_s``: an arc of radius ``v / omega``.

    x' = x + v/omega (sin(theta + omega dt) - sin theta), y' = y - v/omega (cos(theta + omega dt) -
    cos theta); a straight line when omega = 0. The limit of Eq 17 as its step goes to 0.
    """
    dt = check_number("dt_s", dt_s, lo=0.0, lo_open=True, unit="s")
    xy = arc_rollout(state.x_m, state.y_m, state.yaw_rad, np.array([v_mps]), np.array([omega_radps]),
                     np.array([dt]))[0, -1]
    return RobotState(float(xy[0]), float(xy[1]), float(wrap_angle(xy[2])), v_mps, omega_radps)


def arc_rollout(x_m: float, y_m: float, yaw_rad: float, v_mps: np.ndarray, omega_radps: np.ndarray,
                times_s: np.ndarray) -> np.ndarray:
    """Closed-form poses ``(S, T, 3)`` ``[x, y, yaw]`` for S constant commands at T times.

    Vectorised over samples; ``yaw`` is not wrapped. Uses ``sin(w t) / w`` written with a series
    for tiny ``w`` so straight lines and arcs share one formula without division by zero.
    """
    v = np.asarray(v_mps, dtype=np.float64).reshape(-1, 1)
    w = np.asarray(omega_radps, dtype=np.float64).reshape(-1, 1)
    t = np.asarray(times_s, dtype=np.float64).reshape(1, -1)
    phi = w * t  # heading change
    small = np.abs(phi) < 1e-6
    # f = sin(phi)/phi and g = (1 - cos(phi))/phi, series near 0
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(small, 1.0 - phi**2 / 6.0, np.sin(phi) / phi)
        g = np.where(small, phi / 2.0 - phi**3 / 24.0, (1.0 - np.cos(phi)) / phi)
    s = v * t  # arc length
    c0, s0 = math.cos(yaw_rad), math.sin(yaw_rad)
    dx_body = s * f  # along the initial heading
    dy_body = s * g  # to the left
    out = np.empty((v.shape[0], t.shape[1], 3))
    out[..., 0] = x_m + c0 * dx_body - s0 * dy_body
    out[..., 1] = y_m + s0 * dx_body + c0 * dy_body
    out[..., 2] = yaw_rad + phi
    return out


def euler_rollout(state: RobotState, v_mps: float, omega_radps: float, dt_s: float, n_steps: int) -> np.ndarray:
    """Poses ``(n_steps + 1, 3)`` from repeated Eq 17 steps with a constant command (start included)."""
    dt = check_number("dt_s", dt_s, lo=0.0, lo_open=True, unit="s")
    n = int(n_steps)
    if n < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps!r}")
    out = np.empty((n + 1, 3))
    x, y, th = state.x_m, state.y_m, state.yaw_rad
    out[0] = (x, y, th)
    for i in range(1, n + 1):
        x += v_mps * dt * math.cos(th)
        y += v_mps * dt * math.sin(th)
        th += omega_radps * dt
        out[i] = (x, y, th)
    return out
