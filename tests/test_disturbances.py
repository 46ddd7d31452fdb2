"""Disturbance models (issue 15): validation, determinism, what each one does, exact collision cover."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from spraypath.core.control import MovingObstacle, RobotParams, RobotState, SimParams, World, simulate
from spraypath.core.control.disturbances import (Actuation, Disturbances, Pedestrians, PoseNoise, RangeSensing,
                                       place_pedestrians)
from spraypath.core.control.simulate import _between
from spraypath.core.control.tracking_metrics import (OscillationParams, measure_run, omega_reversals, path_errors,
                                           wilson_interval)
from spraypath.core.grid import GridMap


def _corridor(w=60, h=14, res=0.1) -> GridMap:
    occ = np.zeros((h, w), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    return GridMap(occ, resolution=res)


def _run(grid, d=None, *, movers=(), unknown=np.zeros((0, 2), np.int64), exact=False, timeout=20.0):
    path = np.array([[0.8, 0.7], [5.2, 0.7]])
    world = World(known=grid, unknown_cells=unknown, movers=tuple(movers))
    if d is not None:
        world = d.with_pedestrians(world, path)
    return simulate(grid, world, path, RobotState(0.8, 0.7, 0.0), sim=SimParams(record_fan=False, timeout_s=timeout,
                                                                              exact_collisions=exact),
                    disturbances=d), world


@pytest.mark.parametrize("make", [
    lambda: PoseNoise(sigma_xy_m=-0.1),
    lambda: PoseNoise(correlation_s=float("nan")),
    lambda: Actuation(delay_steps=-1),
    lambda: Actuation(delay_steps=1.5),
    lambda: Actuation(omega_bias=2.0),
    lambda: RangeSensing(dropout=1.0),
    lambda: Pedestrians(count=-1),
    lambda: Pedestrians(speed_mps=(1.5, 0.5)),
    lambda: Disturbances(seed=-3),
    lambda: Disturbances(pose="loud"),
    lambda: MovingObstacle(position_m=(1, 1), wander_seed=-1),
    lambda: MovingObstacle(position_m=(1, 1), wander_seed=1, waypoints_m=((0, 0), (1, 1))),
])
def test_bad_parameters_raise_one_clear_error(make):
    with pytest.raises(ValueError):
        make()


def test_no_disturbance_is_todays_simulation():
    g = _corridor()
    a, _ = _run(g, None)
    b, _ = _run(g, Disturbances(seed=5))
    assert np.array_equal(a.trajectory, b.trajectory)
    assert b.estimates is None and a.success


def test_same_seed_same_run_other_seed_other_run():
    g = _corridor()
    d = Disturbances(pose=PoseNoise(sigma_xy_m=0.02, sigma_yaw_rad=0.01),
                     actuation=Actuation(v_slip_sigma=0.1, omega_slip_sigma=0.1), seed=3)
    a, _ = _run(g, d)
    b, _ = _run(g, d)
    c, _ = _run(g, dataclasses.replace(d, seed=4))
    assert np.array_equal(a.trajectory, b.trajectory) and np.array_equal(a.estimates, b.estimates, equal_nan=True)
    assert not np.array_equal(a.trajectory[: len(c.trajectory)], c.trajectory[: len(a.trajectory)])


def test_pose_estimate_error_has_the_asked_spread():
    d = Disturbances(pose=PoseNoise(sigma_xy_m=0.05, sigma_yaw_rad=0.02, correlation_s=0.0), seed=1)
    st = d.start(0.1)
    true = RobotState(1.0, 2.0, 0.3)
    e = np.array([[s.x_m - 1.0, s.y_m - 2.0, s.yaw_rad - 0.3] for s in (st.estimate(true) for _ in range(4000))])
    assert np.std(e[:, 0]) == pytest.approx(0.05, rel=0.1)
    assert np.std(e[:, 2]) == pytest.approx(0.02, rel=0.1)
    assert abs(np.corrcoef(e[:-1, 0], e[1:, 0])[0, 1]) < 0.1  # white
    d2 = Disturbances(pose=PoseNoise(sigma_xy_m=0.05, correlation_s=1.0), seed=1)
    st2 = d2.start(0.1)
    e2 = np.array([st2.estimate(true).x_m - 1.0 for _ in range(4000)])
    assert np.corrcoef(e2[:-1], e2[1:])[0, 1] == pytest.approx(math.exp(-0.1), abs=0.05)
    assert np.std(e2) == pytest.approx(0.05, rel=0.3)


def test_actuation_delay_applies_commands_k_periods_late():
    st = Disturbances(actuation=Actuation(delay_steps=3)).start(0.1)
    cmds = [(0.1 * i, -0.05 * i) for i in range(1, 10)]
    got = [st.actuate(v, w, RobotParams()) for v, w in cmds]
    assert got[:3] == [(0.0, 0.0)] * 3
    assert got[3:] == cmds[:-3]


def test_slip_bias_stays_in_its_range_and_noise_varies():
    biases = [Disturbances(actuation=Actuation(omega_bias=0.1), seed=s).start(0.1).omega_factor for s in range(200)]
    assert min(biases) >= 0.9 and max(biases) <= 1.1 and np.std(biases) > 0.03
    st = Disturbances(actuation=Actuation(v_slip_sigma=0.1), seed=2).start(0.1)
    vs = np.array([st.actuate(1.0, 0.0, RobotParams())[0] for _ in range(2000)])
    assert np.std(vs) == pytest.approx(0.1, rel=0.15) and np.mean(vs) == pytest.approx(1.0, abs=0.01)


def test_sensing_dropout_delays_detection_and_noise_misplaces_cells():
    g = _corridor()
    cells = np.array([[40, 7], [41, 7], [40, 6], [41, 6]])
    world = World(known=g, unknown_cells=cells, sensor_range_m=1.0)
    true = RobotState(3.5, 0.7, 0.0)
    # no dropout: all four at once; 0.9 dropout: on average 10 scans per cell
    st0 = Disturbances(sensing=RangeSensing(dropout=0.0, range_sigma_m=1e-9), seed=1).start(0.1)
    ws0 = world.initial_state()
    assert len(st0.sense(ws0, true, true, g)) == 4
    st = Disturbances(sensing=RangeSensing(dropout=0.9), seed=1).start(0.1)
    ws = world.initial_state()
    scans = []
    for k in range(200):
        if len(st.sense(ws, true, true, g)):
            scans.append(k)
        if ws.sensed.all():
            break
    assert ws.sensed.all() and scans[-1] >= 3  # the last cell came later than the first scan
    # a large range noise puts detections in other cells
    st2 = Disturbances(sensing=RangeSensing(range_sigma_m=0.3), seed=1).start(0.1)
    out = st2.sense(world.initial_state(), true, true, g)
    assert st2.misplaced_cells > 0 and len(out) >= 1


def test_pose_error_shifts_what_the_robot_senses():
    g = _corridor()
    world = World(known=g, unknown_cells=np.array([[40, 7]]), movers=(MovingObstacle((4.0, 0.7), radius_m=0.2),),
                  sensor_range_m=2.0)
    true = RobotState(3.0, 0.7, 0.0)
    est = RobotState(3.0, 0.9, 0.0)  # the robot believes it is 20 cm up
    st = Disturbances(pose=PoseNoise(sigma_xy_m=0.1), seed=1).start(0.1)
    ws = world.initial_state()
    cells = st.sense(ws, true, est, g)
    assert cells.tolist() == [[40, 9]]  # 2 cells up: centre 0.75 m -> 0.95 m
    obs = st.observe_movers(ws.visible_movers(true.xy), true, est)
    assert obs[0, :2] == pytest.approx([4.0, 0.9])


def test_pedestrians_wander_within_the_speed_range_and_never_enter_walls():
    g = _corridor(80, 30)
    path = np.array([[0.8, 1.5], [7.2, 1.5]])
    peds = place_pedestrians(g, path, Pedestrians(count=3, lateral_m=1.0, start_clearance_m=0.5), seed=4)
    assert len(peds) == 3 and all(p.mode == "wander" for p in peds)
    assert peds == place_pedestrians(g, path, Pedestrians(count=3, lateral_m=1.0, start_clearance_m=0.5), seed=4)
    ws = World(known=g, movers=peds).initial_state()
    speeds, headings = [], []
    for _ in range(600):
        ws.step(0.05)
        v = ws.velocities
        speeds.append(np.hypot(*v.T))
        headings.append(np.arctan2(v[:, 1], v[:, 0]))
        assert (g.clearance_at(ws.positions) >= ws.radii - 1e-9).all()
    sp = np.array(speeds)
    assert sp.min() >= 0.5 - 1e-9 and sp.max() <= 1.5 + 1e-9
    assert len(np.unique(np.round(sp[:, 0], 6))) >= 3  # speed redrawn several times in 30 s
    assert np.ptp(np.unwrap(np.array(headings)[:, 0])) > 0.5


def test_exact_cover_finds_a_graze_between_two_samples():
    occ = np.zeros((20, 40), bool)
    occ[10, 20] = True  # one cell: square [2.0, 2.1] x [1.0, 1.1]
    g = GridMap(occ, resolution=0.1)
    # the robot passes below the cell at 0.35 m: both ends 0.45+ m away, the middle 0.35 m
    a = np.array([1.6, 0.65, 0.0])
    v, h, r = 1.0, 0.9, 0.4
    end = a[:2] + [v * h, 0.0]
    ca, cb = float(g.clearance_at(a[:2])), float(g.clearance_at(end))
    assert ca > r and cb > r
    u, cs, _ = _between(g, a, v, 0.0, h, ca, cb, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), r)
    assert u is not None and cs < r
    # a pass at 0.41 m is proven free
    a2 = np.array([1.6, 0.59, 0.0])
    ca2, cb2 = float(g.clearance_at(a2[:2])), float(g.clearance_at(a2[:2] + [v * h, 0.0]))
    assert _between(g, a2, v, 0.0, h, ca2, cb2, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), r)[0] is None
    # a mover crossing the robot's line between the samples
    ma, mb = np.array([[2.05, 1.6]]), np.array([[2.05, -0.3]])
    u, _, cm = _between(g, a2, v, 0.0, h, ca2, cb2, ma, mb, np.array([0.2]), r)
    assert u is not None and cm < r


def test_delay_makes_the_baseline_collide_and_latency_compensation_fixes_it():
    from spraypath.core.control.dwa import DwaParams
    from spraypath.core.experiments.robustness import run_condition, world_for

    spec, grid, pp, sc = world_for("tunnel", 2)
    base, _ = run_condition(grid, sc, condition="delay", seed=2, variant="baseline")
    imp, _ = run_condition(grid, sc, condition="delay", seed=2, variant="latency")
    assert base.metrics.collisions == 1
    assert imp.metrics.success and imp.metrics.collisions == 0
    assert DwaParams().latency_steps == 0  # the default stays the paper's DWA


def test_reversals_oscillation_and_wilson():
    t = np.arange(10) * 0.5
    w = np.array([0.5, 0.1, -0.5, -0.4, 0.0, 0.6, 0.2, -0.31, 0.0, 0.0])
    assert omega_reversals(t, w, 0.3).tolist() == [1.0, 2.5, 3.5]
    assert omega_reversals(t, 0.2 * np.sign(w), 0.3).size == 0  # below the threshold: no turn
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0) and wilson_interval(5, 10)[0] == pytest.approx(0.2366, abs=1e-4)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        OscillationParams(episode_reversals=0)


def test_path_error_is_zero_on_the_path_and_measure_run_counts_episodes():
    g = _corridor()
    res, _ = _run(g)
    err = path_errors(res)
    assert err.max() < 0.05  # a straight corridor: the robot stays on its line
    m = measure_run(res)
    assert m.oscillating is False and m.reversals == 0 and m.path_error_max_m == pytest.approx(err.max())
