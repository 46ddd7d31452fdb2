"""Differential-drive kinematics (Eq 16-17): Euler step, closed-form arc, limits and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.core.control.robot import RobotParams, RobotState, arc_rollout, arc_step, euler_rollout, euler_step, wrap_angle

speeds = st.floats(0.0, 1.5)
turns = st.floats(-1.5, 1.5)
angles = st.floats(-math.pi, math.pi)


def test_euler_step_is_eq17_with_the_old_heading():
    s = RobotState(1.0, 2.0, 0.3)
    n = euler_step(s, 1.2, 0.7, 0.1)
    assert n.x_m == pytest.approx(1.0 + 1.2 * 0.1 * math.cos(0.3))
    assert n.y_m == pytest.approx(2.0 + 1.2 * 0.1 * math.sin(0.3))
    assert n.yaw_rad == pytest.approx(0.3 + 0.07)
    assert (n.v_mps, n.omega_radps) == (1.2, 0.7)


@settings(max_examples=60, deadline=None)
@given(v=speeds, w=turns, yaw=angles)
def test_arc_lies_on_the_circle_of_radius_v_over_omega(v, w, yaw):
    """Closed form vs geometry: every pose is on the circle of radius v/|w| through the start,
    centred to the left (w > 0) or right of the heading, and the heading grows as w t."""
    times = np.linspace(0.0, 2.0, 21)
    p = arc_rollout(0.5, -1.0, yaw, np.array([v]), np.array([w]), times)[0]
    assert np.allclose(p[:, 2], yaw + w * times)
    if abs(w) < 1e-3:  # a straight line of length v t
        assert np.allclose(np.hypot(p[:, 0] - 0.5, p[:, 1] + 1.0), v * times, atol=1e-6)
        return
    R = v / w
    cx, cy = 0.5 - R * math.sin(yaw), -1.0 + R * math.cos(yaw)
    assert np.allclose(np.hypot(p[:, 0] - cx, p[:, 1] - cy), abs(R), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(v=speeds, w=turns, yaw=angles)
def test_euler_converges_to_the_closed_form_at_first_order(v, w, yaw):
    s = RobotState(0.0, 0.0, yaw)
    exact = arc_rollout(0.0, 0.0, yaw, np.array([v]), np.array([w]), np.array([1.0]))[0, -1]
    errs = []
    for n in (10, 20, 40, 80):
        e = euler_rollout(s, v, w, 1.0 / n, n)[-1]
        errs.append(float(np.hypot(*(e[:2] - exact[:2]))))
        assert e[2] == pytest.approx(exact[2])  # heading is integrated exactly by Eq 17
    assert errs[-1] <= errs[0] + 1e-12
    if errs[0] > 1e-9:  # halving dt halves the error (first order), up to rounding
        ratios = [errs[i] / errs[i + 1] for i in range(3)]
        assert all(1.7 < r < 2.3 for r in ratios), ratios
    # the known first-order bound: |error| <= v w T^2 / 2 / n (+ tiny)
    assert errs[0] <= abs(v * w) / 2.0 / 10 + 1e-9


def test_arc_step_matches_rollout_and_wraps_yaw():
    s = RobotState(0.0, 0.0, 3.0)
    n = arc_step(s, 1.0, 1.5, 1.0)
    p = arc_rollout(0.0, 0.0, 3.0, np.array([1.0]), np.array([1.5]), np.array([1.0]))[0, -1]
    assert (n.x_m, n.y_m) == pytest.approx((p[0], p[1]))
    assert -math.pi <= n.yaw_rad < math.pi
    assert n.yaw_rad == pytest.approx(float(wrap_angle(4.5)))


def test_full_turn_returns_to_start():
    w = 1.0
    p = arc_rollout(2.0, 3.0, 0.4, np.array([1.2]), np.array([w]), np.array([2 * math.pi / w]))[0, -1]
    assert p[:2] == pytest.approx([2.0, 3.0], abs=1e-9)


def test_defaults_are_the_papers_limits():
    r = RobotParams()
    assert (r.v_min_mps, r.v_max_mps, r.omega_max_radps) == (0.0, 1.5, 1.5)
    assert r.radius_m == 0.4
    assert r.braking_distance_m(1.5) == pytest.approx(1.5**2 / 2 / r.accel_mps2)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(v_max_mps=float("nan")), "v_max_mps"),
        (dict(v_max_mps=0.0), "v_max_mps"),
        (dict(v_max_mps=-1.0), "v_max_mps"),
        (dict(v_min_mps=-0.1), "v_min_mps"),
        (dict(v_min_mps=2.0), "v_min_mps"),
        (dict(omega_max_radps=0.0), "omega_max_radps"),
        (dict(accel_mps2=float("inf")), "accel_mps2"),
        (dict(alpha_radps2=-3.0), "alpha_radps2"),
        (dict(radius_m=0.0), "radius_m"),
        (dict(radius_m="big"), "radius_m"),
    ],
)
def test_bad_robot_params_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RobotParams(**kwargs)


def test_bad_state_and_period():
    with pytest.raises(ValueError, match="yaw_rad"):
        RobotState(0.0, 0.0, float("nan"))
    with pytest.raises(ValueError, match="dt_s"):
        euler_step(RobotState(0.0, 0.0, 0.0), 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="dt_s"):
        arc_step(RobotState(0.0, 0.0, 0.0), 1.0, 0.0, -0.1)
    with pytest.raises(ValueError, match="n_steps"):
        euler_rollout(RobotState(0.0, 0.0, 0.0), 1.0, 0.0, 0.1, -1)
