"""The EKF's pose bound holds (core/control/estimation.py, paper Sec 4.6.1 strategy (a)): unit tests
of the slip-bias and localiser-error states and the divided-difference scan update, and a
consistency check under the robustness sweep's combined disturbances that the filter on main
(a scan linearised over a quarter cell, every error white) fails."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.control.disturbances import Actuation, Disturbances, PoseNoise
from spraypath.core.control.estimation import Ekf, EkfParams, _expected, ekf_for


def _gm_errors(rng, n, sigma, a):
    e = np.empty((n, 3))
    e[0] = sigma * rng.standard_normal(3)
    for k in range(1, n):
        e[k] = a * e[k - 1] + math.sqrt(1 - a * a) * sigma * rng.standard_normal(3)
    return e


def test_ekf_for_takes_the_disturbance_bounds():
    d = Disturbances(pose=PoseNoise(sigma_xy_m=0.05, sigma_yaw_rad=0.02, correlation_s=1.0),
                     actuation=Actuation(v_slip_sigma=0.1, omega_slip_sigma=0.3, v_bias=0.05, omega_bias=0.11))
    p = ekf_for(d)
    assert (p.slip_v_bias, p.slip_omega_bias) == (0.05, 0.11)
    assert p.odom_omega_sigma == 0.3 and p.odom_v_sigma == 0.1  # the slip's
    assert ekf_for(Disturbances(pose=PoseNoise(sigma_xy_m=0.05))).odom_v_sigma == 0.05  # the floor
    assert (p.vision_correlation_s, p.vision_inflation) == (1.0, 1.0)
    assert ekf_for(None) == EkfParams() and ekf_for(Disturbances()) == EkfParams()


def test_the_turn_rate_bias_state_learns_a_per_run_slip():
    """Driving a circle whose real turn rate is 10 % above the wheels' command, with a noisy absolute
    pose, the omega-bias state converges to the bias; without the state the heading error grows
    beyond the filter's own 3-sigma bound."""
    rng = np.random.default_rng(3)
    dt, v, w, bias, sig = 0.1, 0.4, 0.8, 0.10, 0.05
    errs = {}
    for informed in (True, False):
        p = EkfParams(slip_omega_bias=0.11 if informed else 0.0, odom_omega_sigma=0.02, odom_v_sigma=0.02)
        f = Ekf(p, np.zeros(3))
        x = np.zeros(3)
        out = 0
        for k in range(300):
            th = x[2]
            x = x + np.array([v / (w * (1 + bias)) * (math.sin(th + w * (1 + bias) * dt) - math.sin(th)),
                              -v / (w * (1 + bias)) * (math.cos(th + w * (1 + bias) * dt) - math.cos(th)),
                              w * (1 + bias) * dt])
            f.predict(v, w, dt)
            if k % 10 == 0:  # a pose fix once a second, heading not measured well
                f.update_pose(x + np.array([sig, sig, 0.5]) * rng.standard_normal(3), sig, 0.5)
            yaw_err = abs((f.x[2] - x[2] + math.pi) % (2 * math.pi) - math.pi)
            out += k > 100 and yaw_err > f.yaw_error_bound_rad()
        errs[informed] = out
        if informed:
            assert f.x[4] == pytest.approx(bias, abs=0.01)
    assert errs[True] <= 2 and errs[False] > 50


def test_a_correlated_localiser_is_a_state_and_its_bound_holds():
    """A standing robot fixed only by a localiser whose error is Gauss-Markov (1 s at 10 Hz): taken
    as white (inflation 1) the covariance shrinks far below the error (NEES >> 2); as a state the
    filter knows the fixes do not average out (mean position NEES at most 3)."""
    rng = np.random.default_rng(5)
    sig, a, n = 0.05, math.exp(-0.1), 3000
    e = _gm_errors(rng, n, sig, a)
    nees = {}
    for tau in (0.0, 1.0):
        f = Ekf(EkfParams(vision_correlation_s=tau, vision_inflation=1.0), np.zeros(3))
        for k in range(n):
            if k:
                f.predict(0.0, 0.0, 0.1)
            f.update_pose(e[k], sig, 0.02)
            f.check(np.zeros(2))
        nees[tau] = float(np.mean([h[2] for h in f.history]))
    assert nees[1.0] < 3.0
    assert nees[0.0] > 10.0


def test_divided_differences_flag_a_beam_on_a_jagged_wall():
    """A wall with a one-cell step: the beam that hits at the step has a large second difference over
    half a cell (its linearisation variance), a beam square to a flat stretch none."""
    occ = np.zeros((40, 40), bool)
    occ[:, 30:] = True
    occ[20:, 29] = True  # a step of one cell in the wall at y = 2.0 m
    angles = np.array([0.0, math.atan2(0.02, 1.0)])
    r0, H, D2 = _expected(occ, 0.1, 0.0, 0.0, 1.95, 1.0, 0.0, angles, 5.0, 0.05, 0.01)
    assert r0[0] == pytest.approx(3.0 - 1.95)
    assert H[0, 0] == pytest.approx(-1.0) and abs(D2[0, :2]).max() < 1e-9
    assert D2[0, 2] == pytest.approx(1.05 * (1 / math.cos(0.01) - 1))  # the flat wall's 1 / cos curvature
    r0, H, D2 = _expected(occ, 0.1, 0.0, 0.0, 1.95, 2.0, 0.0, angles[:1], 5.0, 0.05, 0.01)
    assert abs(D2[0, 1]) == pytest.approx(0.05)  # half the one-cell range jump either side of the step


@pytest.fixture(scope="module")
def combined_runs():
    from spraypath.core.experiments.ekf_consistency import run_consistency

    runs = [("tunnel", 3), ("depot", 2), ("tunnel", 5)]
    return {f: [run_consistency(m, s, "combined", f) for m, s in runs] for f in ("main", "informed")}


def test_the_bound_holds_under_the_combined_disturbances(combined_runs):
    """Fixed seeds, the sweep's combined disturbances and the ``all`` variant's DWA: the true position
    error exceeds the informed filter's bound at under 1 % of the steps (a 99.7 % bound) and its
    mean NEES is under 5 (2 if consistent); the filter on main (quarter-cell scan linearisation
    against the grown map, white slip and localiser errors) fails both (benchmarks/
    bench_ekf_consistency.py, seeds 1-4: 16 % of the steps, mean NEES 87)."""
    from spraypath.core.experiments.ekf_consistency import summarise

    rows = {r["filter"]: r for r in summarise([r for rs in combined_runs.values() for r in rs])}
    new, old = rows["informed"], rows["main"]
    assert new["steps"] > 1000 and old["steps"] > 1000
    assert new["exceed_frac"] < 0.01 and new["nees_mean"] < 5.0
    assert old["exceed_frac"] > 0.05 and old["nees_mean"] > 10.0
