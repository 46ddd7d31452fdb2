"""DWA (Sec 2.4): the exact clearance field, the dynamic window, admissibility against an exact
oracle (``GridMap.clearance_at``), moving obstacles, the look-ahead, and parameter validation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.core.clearance import ClearanceField, clearance_field
from spraypath.core.control.dwa import (
    DwaParams,
    RecoveryParams,
    dwa_step,
    dynamic_window,
    safety_bar,
    visible_target,
)
from spraypath.core.control.path import TrackPath
from spraypath.core.control.robot import RobotParams, RobotState, arc_rollout
from spraypath.core.grid import GridMap


def random_grid(seed: int, *, shape=(30, 40), density=0.15, res=0.25, origin=(1.5, -2.0)) -> GridMap:
    rng = np.random.default_rng(seed)
    return GridMap(rng.random(shape) < density, resolution=res, origin=origin)


def corridor(length_cells=80, width_cells=12, res=0.1) -> GridMap:
    occ = np.zeros((width_cells + 2, length_cells), bool)
    occ[0, :] = occ[-1, :] = True
    return GridMap(occ, resolution=res)


# ---------------------------------------------------------------- clearance field
@pytest.mark.parametrize("seed, res", [(0, 1.0), (1, 0.25), (2, 0.05)])
def test_field_equals_exact_clearance_to_squares(seed, res):
    g = random_grid(seed, res=res, density=0.2)
    f = ClearanceField.build(g)
    rng = np.random.default_rng(seed + 10)
    lo = np.asarray(g.origin)
    pts = lo + rng.random((4000, 2)) * np.asarray(g.size_m)
    assert np.allclose(f.at(pts), g.clearance_at(pts), atol=1e-9)
    centres = g.cell_to_grid_m(np.stack(np.meshgrid(np.arange(g.width), np.arange(g.height)), -1).reshape(-1, 2))
    assert np.allclose(f.centre_clearance_m.ravel(), g.clearance_at(centres), atol=1e-6)


def test_field_off_map_is_blocked_and_empty_map_is_clear():
    g = random_grid(3)
    f = clearance_field(g)
    assert f.at(np.array([g.origin[0] - 0.01, g.origin[1] + 1.0])) == 0.0
    empty = GridMap(np.zeros((5, 5), bool))
    assert clearance_field(empty).at(np.array([2.5, 2.5])) == math.inf


def test_field_is_cached_per_grid_instance_and_never_stale():
    g = random_grid(4)
    assert clearance_field(g).tiles is clearance_field(g).tiles  # built once, the lattices shared
    g2 = g.with_obstacles([(5, 5)])
    assert clearance_field(g2).tiles is not clearance_field(g).tiles
    assert clearance_field(g2).at(g2.cell_to_grid_m((5, 5))) == 0.0


def test_cached_fields_die_with_their_grids():
    import gc
    import weakref

    from spraypath.core.clearance.field import _FIELDS

    g = random_grid(5)
    f = clearance_field(g).with_obstacles([(3, 3)])
    ref = weakref.ref(f.grid)
    n = len(_FIELDS)
    del f
    gc.collect()
    assert ref() is None and len(_FIELDS) < n  # the cache held no reference to its key


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 12))
def test_local_update_is_exact_within_cap(seed, n):
    g = random_grid(seed % 7, res=0.2)
    f = clearance_field(g)
    rng = np.random.default_rng(seed)
    cells = np.stack([rng.integers(0, g.width, n), rng.integers(0, g.height, n)], axis=1)
    cap = 1.0
    f2 = f.with_obstacles(cells, cap_m=cap)
    g2 = f2.grid
    assert (g2.occupancy[cells[:, 1], cells[:, 0]]).all()
    assert clearance_field(g2).tiles is f2.tiles
    pts = np.asarray(g.origin) + rng.random((1500, 2)) * np.asarray(g.size_m)
    exact = g2.clearance_at(pts)
    got = f2.at(pts)
    near = exact <= cap - 0.5 * g.resolution
    assert np.allclose(got[near], exact[near], atol=1e-9)
    assert (got >= exact - 1e-9).all()  # never optimistic
    assert np.allclose(f.at(pts), g.clearance_at(pts), atol=1e-9)  # the old field is untouched


# ---------------------------------------------------------------- dynamic window and sampling
def test_dynamic_window_respects_limits_and_accelerations():
    r = RobotParams()
    lo_v, hi_v, lo_w, hi_w = dynamic_window(RobotState(0, 0, 0, 1.45, 1.4), r, 0.1)
    assert (lo_v, hi_v) == pytest.approx((1.35, 1.5))
    assert (lo_w, hi_w) == pytest.approx((1.1, 1.5))
    lo_v, hi_v, *_ = dynamic_window(RobotState(0, 0, 0, 0.0, 0.0), r, 0.1)
    assert (lo_v, hi_v) == pytest.approx((0.0, 0.1))
    # an out-of-range speed is pulled back, never an empty window
    lo_v, hi_v, *_ = dynamic_window(RobotState(0, 0, 0, 3.0, 0.0), r, 0.1)
    assert lo_v <= hi_v <= r.v_max_mps


def test_step_samples_the_window_and_bounds_the_fan():
    g = corridor()
    s = RobotState(1.0, 0.7, 0.0, 0.5, 0.0)
    d = dwa_step(s, np.array([[1.0, 0.7], [7.5, 0.7]]), clearance=g)
    p = DwaParams()
    assert d.samples.shape == (p.n_v * p.n_omega, 2)
    assert d.samples[:, 0].min() == pytest.approx(0.4) and d.samples[:, 0].max() == pytest.approx(0.6)
    assert d.samples[:, 1].min() == pytest.approx(-0.3) and d.samples[:, 1].max() == pytest.approx(0.3)
    assert len(d.fan) <= p.fan_size
    assert np.allclose(d.fan[0], d.trajectory[:, :2])  # chosen first
    # straight corridor, heading along the path: speed up, go straight
    assert d.ok and d.v_mps == pytest.approx(0.6) and abs(d.omega_radps) < 0.05


def rollout_points(state: RobotState, v: float, w: float, p: DwaParams, r: RobotParams) -> np.ndarray:
    """Dense oracle rollout: horizon at constant (v, w), then full braking on the same curvature."""
    t = np.linspace(0.0, p.horizon_s, 200)
    pts = arc_rollout(state.x_m, state.y_m, state.yaw_rad, np.array([v]), np.array([w]), t)[0]
    if v <= 1e-12:
        return pts[:, :2]
    e = pts[-1]
    L = v * v / (2 * r.accel_mps2)
    s = np.linspace(0.0, L, 200)
    k = w / v
    tail = arc_rollout(e[0], e[1], e[2], np.array([1.0]), np.array([k]), s)[0]
    return np.vstack([pts[:, :2], tail[:, :2]])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_admissible_rollouts_never_touch_the_static_map(seed):
    """Oracle: every admissible sample's dense rollout + braking tail keeps radius + hard margin
    from every obstacle square (``GridMap.clearance_at``), minus the sampling slack."""
    g = random_grid(seed % 5, shape=(40, 40), res=0.2, density=0.08, origin=(0.0, 0.0))
    rng = np.random.default_rng(seed)
    f = clearance_field(g)
    r, p = RobotParams(), DwaParams()
    for _ in range(50):  # a free start pose
        xy = rng.random(2) * np.asarray(g.size_m)
        if f.at(xy) > r.radius_m + p.safety_margin_m:
            break
    else:
        return
    s = RobotState(xy[0], xy[1], rng.uniform(-math.pi, math.pi), rng.uniform(0, 1.5), rng.uniform(-1.5, 1.5))
    path = np.array([xy, xy + [3.0, 2.0]])
    d = dwa_step(s, path, clearance=f, robot=r, params=p)
    idx = np.nonzero(d.admissible)[0]
    for i in idx[:: max(1, len(idx) // 40)]:
        pts = rollout_points(s, *d.samples[i], p, r)
        on = (pts >= 0).all(axis=1) & (pts <= np.asarray(g.size_m)).all(axis=1)
        assert on.all()
        assert g.clearance_at(pts).min() >= r.radius_m + p.hard_margin_m - 4e-3


def test_obstacle_inside_braking_distance_forces_a_turn_or_stop():
    g = corridor(length_cells=60, width_cells=20)
    # a wall across the corridor at x = 2.2 m: at 1.2 m/s the robot can no longer keep its speed
    g = g.with_obstacles([(22, y) for y in range(g.height)])
    s = RobotState(0.5, 1.1, 0.0, 1.2, 0.0)
    d = dwa_step(s, np.array([[0.5, 1.1], [5.5, 1.1]]), clearance=g)
    for i in np.nonzero(d.admissible)[0]:
        pts = rollout_points(s, *d.samples[i], DwaParams(), RobotParams())
        assert g.clearance_at(pts).min() >= 0.4
    assert d.v_mps < 1.2  # it brakes


def test_moving_obstacle_on_collision_course_is_avoided():
    g = GridMap(np.zeros((40, 80), bool), resolution=0.1)
    s = RobotState(1.0, 2.0, 0.0, 1.0, 0.0)
    path = np.array([[1.0, 2.0], [7.0, 2.0]])
    mover = np.array([[2.6, 2.0, -0.5, 0.0, 0.3]])  # head-on
    d = dwa_step(s, path, mover, clearance=g)
    free = dwa_step(s, path, None, clearance=g)
    assert d.admissible.sum() < free.admissible.sum()
    assert np.isfinite(free.costs).all() and np.isfinite(d.costs[d.admissible]).all()  # an empty map
    # an admissible rollout keeps clear of where the mover will be and of where it is now
    for i in np.nonzero(d.admissible)[0]:
        v, w = d.samples[i]
        t = np.linspace(0, 0.5, 50)
        pts = arc_rollout(s.x_m, s.y_m, s.yaw_rad, np.array([v]), np.array([w]), t)[0, :, :2]
        m = mover[0, :2] + mover[0, 2:4] * t[:, None]
        assert (np.hypot(*(pts - m).T) - 0.3).min() >= 0.4
        assert (np.hypot(*(pts - mover[0, :2]).T) - 0.3).min() >= 0.4


def test_nothing_admissible_means_emergency_brake():
    # boxed in tightly: every motion leaves the safety bar except standing still... and the
    # bar needs the robot already too close, so all rollouts fail
    g = GridMap(np.zeros((20, 20), bool), resolution=0.1)
    s = RobotState(1.0, 1.0, 0.0, 1.0, 0.5)
    wall = np.array([[1.45, 1.0, 0.0, 0.0, 0.001]])
    d = dwa_step(s, np.array([[1.0, 1.0], [2.0, 1.0]]), wall, clearance=g)
    assert not d.ok and d.cost == math.inf
    assert d.v_mps == pytest.approx(0.9)  # v - a dt
    assert d.omega_radps == pytest.approx(0.45)  # same curvature


def test_visible_target_does_not_cut_the_corner():
    """A turn round a pillar: the plain look-ahead lies beyond the corner and the straight line to
    it grazes the pillar; the chosen target is reachable in a straight line (PythonRobotics #379)."""
    occ = np.zeros((30, 30), bool)
    occ[0:20, 10:30] = True  # the pillar: x in [1, 3] m, y in [0, 2] m
    g = GridMap(occ, resolution=0.1)
    f = clearance_field(g)
    tp = TrackPath.from_points(np.array([[0.5, 1.0], [0.5, 2.5], [2.8, 2.5]]))  # up its left side, then over it
    xy = np.array([0.5, 1.5])
    s0 = tp.project(xy)[0]
    plain = tp.point_at(s0 + 1.5)
    target, s_t = visible_target(tp, xy, s0, 1.5, f, bar=0.45)
    assert f.at(np.linspace(xy, plain, 50)).min() < 0.45  # the plain look-ahead cuts the corner
    assert f.at(np.linspace(xy, target, 50)).min() >= 0.45 - 1e-9
    assert s0 < s_t < s0 + 1.5  # still ahead on the path


def test_safety_bar_gives_up_at_most_half_a_margin():
    p, r = DwaParams(), RobotParams()
    assert safety_bar(5.0, params=p, robot=r) == pytest.approx(0.45)
    assert safety_bar(0.45, params=p, robot=r) == pytest.approx(0.425)
    assert safety_bar(0.41, params=p, robot=r) == pytest.approx(0.41)  # the hard floor


def test_step_is_deterministic_and_arrays_are_consistent():
    g = random_grid(5, res=0.2, density=0.05, origin=(0.0, 0.0))
    s = RobotState(2.0, 2.0, 0.3, 0.4, 0.1)
    path = np.array([[2.0, 2.0], [6.0, 4.0]])
    a = dwa_step(s, path, clearance=g)
    b = dwa_step(s, path, clearance=g)
    assert (a.v_mps, a.omega_radps) == (b.v_mps, b.omega_radps)
    assert np.array_equal(a.costs, b.costs)
    n = len(a.samples)
    assert a.costs.shape == a.admissible.shape == a.min_clearance_m.shape == (n,)
    assert a.endpoints_m.shape == (n, 2)
    assert np.isinf(a.costs[~a.admissible]).all() and np.isfinite(a.costs[a.admissible]).all()


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(horizon_s=0.0), "horizon_s"),
        (dict(horizon_s=float("nan")), "horizon_s"),
        (dict(dt_s=0.0), "dt_s"),
        (dict(dt_s=1.0), "dt_s"),  # longer than the horizon
        (dict(n_v=0), "n_v"),
        (dict(n_omega=2.5), "n_omega"),
        (dict(check_step_m=-0.1), "check_step_m"),
        (dict(safety_margin_m=0.001), "safety_margin_m"),  # below the hard margin
        (dict(hard_margin_m=-1.0), "hard_margin_m"),
        (dict(lookahead_m=0.0), "lookahead_m"),
        (dict(w_heading=-1.0), "w_heading"),
        (dict(mover_growth_mps=float("inf")), "mover_growth_mps"),
        (dict(goal_slowdown=0.0), "goal_slowdown"),
        (dict(fan_size=-1), "fan_size"),
    ],
)
def test_bad_dwa_params_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        DwaParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [(dict(stuck_window_s=0.0), "stuck_window_s"), (dict(lookahead_gain=0.5), "lookahead_gain"),
     (dict(max_recoveries=0), "max_recoveries"), (dict(escape_m=float("nan")), "escape_m")],
)
def test_bad_recovery_params_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RecoveryParams(**kwargs)


def test_bad_step_arguments():
    g = corridor()
    s = RobotState(1.0, 0.7, 0.0)
    with pytest.raises(ValueError, match="path_m"):
        dwa_step(s, np.zeros((0, 2)), clearance=g)
    with pytest.raises(ValueError, match="path_m"):
        dwa_step(s, np.array([[0.0, np.nan]]), clearance=g)
    with pytest.raises(ValueError, match="obstacles"):
        dwa_step(s, np.array([[1.0, 0.7], [2.0, 0.7]]), np.zeros((2, 3)), clearance=g)
    with pytest.raises(ValueError, match="clearance"):
        dwa_step(s, np.array([[1.0, 0.7], [2.0, 0.7]]), clearance="map")
    with pytest.raises(ValueError, match="state"):
        dwa_step((1.0, 0.7, 0.0), np.array([[1.0, 0.7], [2.0, 0.7]]), clearance=g)


def test_dwa_params_are_json_friendly():
    """What a run's JSON stores: plain JSON scalars (no numpy types, no NaN/inf), read back to the same params."""
    from dataclasses import asdict, replace

    for p in (DwaParams(), replace(DwaParams(), horizon_s=0.8, n_v=11, braking_tail=False, latency_steps=2)):
        d = asdict(p)
        assert d and all(type(v) in (bool, int, float, str) for v in d.values()), d
        text = json.dumps(d, allow_nan=False)  # strict JSON: raises on NaN or inf
        assert DwaParams(**json.loads(text)) == p
