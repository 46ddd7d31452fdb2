"""State estimation (paper Sec 4.6.1, strategy (a)): an extended Kalman filter that fuses wheel
odometry with LiDAR range scans against the known map and a noisier second pose sensor, and gives
the pose covariance the safety threshold grows with.

The paper proposes "EKF fusion of LiDAR and monocular vision, which reduces the ranging error to
+-0.8 cm and increases the safety threshold when the obstacle confidence is low". Ours, for the
simulation (:func:`core.control.simulate.simulate` with ``estimator=EkfParams(...)``):

* **State** ``[x, y, theta, b_v, b_w, e_x, e_y, e_theta]``, covariance ``P``: the pose, the slip's
  per-run biases and the localiser's correlated error (:class:`Ekf`; :func:`ekf_for` tells the
  filter the disturbance bounds, as the safety filter is told them).
* **Predict** with wheel odometry: the command at the wheels (after any actuation delay: odometry
  reads what the wheels did, so the delay needs no model here), times ``1 + b`` (the estimated
  slip bias), the closed-form arc; process noise ``(odom_v_sigma v)^2`` and
  ``(odom_omega_sigma omega)^2`` (plus a small floor) through the motion Jacobian.
* **Update with a scan**: ``beams`` rays from the *true* pose on the *true* map (every static
  obstacle square, unknown cells included; movers and small obstacles are not cast), each range
  plus Gaussian noise of ``lidar_sigma_m``; the expected ranges are cast on the robot's *known*
  map from the estimate, their Jacobian by central divided differences of the cast over one
  deviation of the pose (at least half a cell), and each beam's second differences added to its
  variance (``divided_differences``: a grid's ranges jump by a cell along a jagged wall, and a
  quarter-cell finite difference made such a beam look exact). A beam whose innovation
  exceeds ``gate_sigmas`` of its predicted deviation is dropped (an obstacle the map does not
  hold, or a beam that grazes a corner), as are beams at maximum range.
* **Update with the second sensor** (the vision stand-in): the pose the simulation's localiser
  reports (:class:`~core.control.disturbances.PoseNoise`, its error correlated over about a second):
  its error a Gauss-Markov state (``vision_correlation_s`` > 0), or white with a standard deviation
  ``vision_inflation`` times the localiser's (the inflation pays for the correlation then not modelled).

Consistency (``benchmarks/bench_ekf_consistency.py``, :mod:`core.experiments.ekf_consistency`):
the share of steps whose true error exceeds :meth:`Ekf.pose_error_bound_m` and the position NEES
against its chi-square expectation (Bar-Shalom, Li and Kirubarajan 2001, Sec 5.4); docs/robustness.md.

Rays are cast exactly through the grid (Amanatides-Woo traversal) in one numba kernel.
:meth:`Ekf.pose_error_bound_m` is the radial bound the safety filter uses: the 99.7 % quantile of
a two-dimensional Gaussian along the covariance's major axis (3.44 standard deviations).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..grid import GridMap
from ..params import param, validate_params

__all__ = ["EkfParams", "Ekf", "cast_rays", "ekf_for"]


@dataclass(frozen=True)
class EkfParams:
    """The EKF's sensors and noise (ours; the paper gives only the +-2 cm and +-0.8 cm figures)."""

    beams: int = param(24, lo=3, hi=720, doc="""LiDAR beams per scan, evenly spread over 360 deg.""")
    lidar_range_m: float = param(
        5.0, unit="m", lo=0.0, lo_open=True, hi=1000.0, doc="""Largest range [m] a beam returns (beyond: no return).""",
        why="""beyond any robot sensor; each beam is cast across the map up to this range""")
    lidar_sigma_m: float = param(
        0.02, unit="m", lo=0.0, lo_open=True, hi=10.0, source="Sec 4.6.1",
        doc="""Standard deviation [m] of a range (Sec 4.6.1's +-2 cm).""",
        why="""a range deviation of metres is no range""")
    lidar_inflation: float = param(
        4.0, lo=1.0, hi=1000.0,
        doc="""The range deviation as the update uses it = this x ``lidar_sigma_m`` (the map's cells and
        the finite-difference Jacobian are coarser than the noise: with 1 the true error exceeded the
        3.44-sigma bound at 4-7 % of the steps in our runs, with 4 at 0-1 % under pose noise).""",
        why="""beyond it the scans carry no weight""")
    odom_v_sigma: float = param(
        0.15, lo=0.0, hi=10.0,
        doc="""Odometry's linear-speed standard deviation [fraction of the speed] (it must cover the slip's
        per-run bias, which is not white: 0.1 let the true error exceed the bound far more often).""",
        why="""ten times the speed""")
    odom_omega_sigma: float = param(
        0.2, lo=0.0, hi=10.0, doc="""Odometry's angular-speed standard deviation [fraction of the turn rate] (likewise).""",
        why="""as odom_v_sigma""")
    vision_inflation: float = param(
        2.0, lo=1.0, hi=1000.0, doc="""The second sensor's deviation as used = this x the localiser's.""",
        why="""beyond it the second sensor carries no weight""")
    vision_floor_m: float = param(
        0.005, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Smallest position deviation [m] the second sensor is given (a perfect localiser still is not).""",
        why="""beyond any map""")
    gate_sigmas: float = param(3.0, lo=0.0, lo_open=True, hi=100.0, doc="""Innovation gate [standard deviations].""",
        why="""far beyond any tail a gate needs""")
    bound_sigmas: float = param(
        3.44, lo=0.0, hi=100.0, doc="""Radial standard deviations of :meth:`Ekf.pose_error_bound_m` (3.44: 99.7 % in 2-D).""",
        why="""far beyond any tail a bound needs""")
    bound_floor_m: float = param(
        0.01, unit="m", lo=0.0, hi=1000.0,
        doc="""Smallest position bound [m] :meth:`Ekf.pose_error_bound_m` gives (the odometry's per-run slip
        bias is not white noise, so the covariance alone can be too confident).""",
        why="""beyond any map""")

    divided_differences: bool = param(
        True, doc="""Linearise the scan over the pose's own deviation (steps of one deviation, at least half a
        cell) and add each beam's second divided differences to its variance (a divided-difference
        filter); False: steps of a quarter cell, no linearisation variance.""")
    scan_prior_map: bool = param(
        True, doc="""Match scans against the known map the run started with (True), not the one that grew by
        the cells sensed since: those were placed through the estimated pose, so matching them feeds
        the pose's own error back as evidence.""")
    slip_v_bias: float = param(
        0.0, lo=0.0, hi=1.0,
        doc="""Largest per-run bias [fraction] of the ground speed against the wheels' (the slip the robot is
        told of, :attr:`~core.control.disturbances.Actuation.v_bias`): a state of the filter with prior
        deviation this / sqrt(3) (0: no bias).""",
        why="""a bias of 100 % is no odometry""")
    slip_omega_bias: float = param(
        0.0, lo=0.0, hi=1.0,
        doc="""Largest per-run bias [fraction] of the turn rate (the turning deviation,
        :attr:`~core.control.disturbances.Actuation.omega_bias`): a state with prior deviation this (0: none).""",
        why="""as slip_v_bias""")
    vision_correlation_s: float = param(
        0.0, unit="s", lo=0.0, hi=1000.0,
        doc="""Correlation time [s] of the second sensor's error (the localiser's,
        :attr:`~core.control.disturbances.PoseNoise.correlation_s`): > 0 makes that error a Gauss-Markov
        state instead of white noise (0: white, inflated by ``vision_inflation``).""",
        why="""beyond any run""")

    def __post_init__(self) -> None:
        validate_params(self)


@njit(cache=True)
def _cast(occ, res, ox, oy, x, y, th, max_r):
    """Range [m] from (x, y) along th to the first obstacle cell of ``occ`` (max_r if none;
    leaving the map counts as a return there). Amanatides-Woo traversal, exact."""
    h, w = occ.shape
    gx = (x - ox) / res
    gy = (y - oy) / res
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    if ix < 0 or iy < 0 or ix >= w or iy >= h:
        return 0.0
    if occ[iy, ix]:
        return 0.0
    dx = math.cos(th)
    dy = math.sin(th)
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    t_dx = abs(1.0 / dx) if abs(dx) > 1e-12 else math.inf
    t_dy = abs(1.0 / dy) if abs(dy) > 1e-12 else math.inf
    if dx > 0:
        t_mx = (ix + 1 - gx) * t_dx
    elif dx < 0:
        t_mx = (gx - ix) * t_dx
    else:
        t_mx = math.inf
    if dy > 0:
        t_my = (iy + 1 - gy) * t_dy
    elif dy < 0:
        t_my = (gy - iy) * t_dy
    else:
        t_my = math.inf
    lim = max_r / res
    while True:
        if t_mx < t_my:
            t = t_mx
            ix += step_x
            t_mx += t_dx
        else:
            t = t_my
            iy += step_y
            t_my += t_dy
        if t >= lim:
            return max_r
        if ix < 0 or iy < 0 or ix >= w or iy >= h:
            return t * res
        if occ[iy, ix]:
            return t * res


@njit(cache=True)
def cast_rays(occ, res, ox, oy, x, y, th, angles, max_r):
    """``(B,)`` ranges [m] of beams at ``angles`` (robot frame) from the pose (x, y, th)."""
    out = np.empty(angles.shape[0])
    for i in range(angles.shape[0]):
        out[i] = _cast(occ, res, ox, oy, x, y, th + angles[i], max_r)
    return out


@njit(cache=True)
def _expected(occ, res, ox, oy, x, y, th, angles, max_r, d, d_th):
    """Expected ranges at the estimate, their Jacobian ``(B, 3)`` by central divided differences of
    step ``d`` [m] in x and y and ``d_th`` [rad] in heading, and each beam's second divided
    differences ``(B, 3)`` (the casts' curvature and jumps over those steps)."""
    n = angles.shape[0]
    r0 = cast_rays(occ, res, ox, oy, x, y, th, angles, max_r)
    H = np.empty((n, 3))
    D2 = np.empty((n, 3))
    rxp = cast_rays(occ, res, ox, oy, x + d, y, th, angles, max_r)
    rxm = cast_rays(occ, res, ox, oy, x - d, y, th, angles, max_r)
    ryp = cast_rays(occ, res, ox, oy, x, y + d, th, angles, max_r)
    rym = cast_rays(occ, res, ox, oy, x, y - d, th, angles, max_r)
    rtp = cast_rays(occ, res, ox, oy, x, y, th + d_th, angles, max_r)
    rtm = cast_rays(occ, res, ox, oy, x, y, th - d_th, angles, max_r)
    for i in range(n):
        H[i, 0] = (rxp[i] - rxm[i]) / (2 * d)
        H[i, 1] = (ryp[i] - rym[i]) / (2 * d)
        H[i, 2] = (rtp[i] - rtm[i]) / (2 * d_th)
        D2[i, 0] = 0.5 * (rxp[i] + rxm[i] - 2 * r0[i])
        D2[i, 1] = 0.5 * (ryp[i] + rym[i] - 2 * r0[i])
        D2[i, 2] = 0.5 * (rtp[i] + rtm[i] - 2 * r0[i])
    return r0, H, D2


class Ekf:
    """The filter of one run (mutable).

    The state is ``[x, y, theta, b_v, b_w, e_x, e_y, e_theta]``: the pose, the odometry's per-run
    slip biases (the ground speed is the wheels' ``(1 + b)`` times; prior deviation ``slip_*_bias``)
    and the localiser's correlated error (a first-order Gauss-Markov process of correlation time
    ``vision_correlation_s``). Both augmentations are the textbook treatment of errors that are not
    white: a constant bias estimated as a state (Thrun, Burgard and Fox 2005, Probabilistic
    Robotics, Sec 5.4 and 7.4; Roumeliotis and Bekey 1997 for odometry) and coloured measurement
    noise as a state (Bar-Shalom, Li and Kirubarajan 2001, Estimation with Applications to Tracking
    and Navigation, Sec 8.2). States a run does not use keep zero variance and change nothing.
    """

    N = 8
    """State dimension."""

    def __init__(self, params: EkfParams, x0: np.ndarray, *, sigma_xy_m: float = 0.02, sigma_yaw_rad: float = 0.01,
                 seed: int = 0) -> None:
        self.p = params
        self.x = np.zeros(self.N)
        self.x[:3] = np.asarray(x0, dtype=np.float64).reshape(3)
        bv, bw = params.slip_v_bias, params.slip_omega_bias
        # a bias uniform in [-b, b] has variance b^2 / 3; one of magnitude in a band up to b, at most b^2
        self.P = np.diag([sigma_xy_m ** 2, sigma_xy_m ** 2, sigma_yaw_rad ** 2, bv ** 2 / 3.0, bw ** 2, 0.0, 0.0, 0.0])
        self.angles = np.linspace(-math.pi, math.pi, params.beams, endpoint=False)
        self._rng = np.random.default_rng([int(seed), 77])
        self._vision_sig: np.ndarray | None = None
        self._prior: GridMap | None = None
        self.used_beams = 0
        """Beams the last scan update kept (after the gate)."""
        self.history: list[tuple[float, float, float]] = []
        """``(position error [m], bound [m], position NEES)`` of each :meth:`check`."""

    # ------------------------------------------------------------------ predict
    def predict(self, v: float, w: float, dt: float) -> None:
        """Odometry step with the wheels' command ``(v, w)``, corrected by the estimated slip bias."""
        x, y, th = self.x[:3]
        fv, fw = 1.0 + self.x[3], 1.0 + self.x[4]
        v0, w0 = v, w
        v, w = v0 * fv, w0 * fw
        if abs(w) < 1e-9:
            nx, ny = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
            jx, jy = -v * dt * math.sin(th), v * dt * math.cos(th)
            gv = np.array([dt * math.cos(th), dt * math.sin(th), 0.0])
            gw = np.array([-0.5 * v * dt * dt * math.sin(th), 0.5 * v * dt * dt * math.cos(th), dt])
        else:
            r = v / w
            nx = x + r * (math.sin(th + w * dt) - math.sin(th))
            ny = y - r * (math.cos(th + w * dt) - math.cos(th))
            jx = r * (math.cos(th + w * dt) - math.cos(th))
            jy = r * (math.sin(th + w * dt) - math.sin(th))
            gv = np.array([(math.sin(th + w * dt) - math.sin(th)) / w, -(math.cos(th + w * dt) - math.cos(th)) / w, 0.0])
            gw = np.array([r * dt * math.cos(th + w * dt) - r / w * (math.sin(th + w * dt) - math.sin(th)),
                           r * dt * math.sin(th + w * dt) + r / w * (math.cos(th + w * dt) - math.cos(th)), dt])
        F = np.eye(self.N)
        F[0, 2], F[1, 2] = jx, jy
        F[:3, 3] = gv * v0  # d pose / d b_v
        F[:3, 4] = gw * w0  # d pose / d b_w
        sv = (self.p.odom_v_sigma * abs(v0)) ** 2 + 1e-6
        sw = (self.p.odom_omega_sigma * abs(w0)) ** 2 + 1e-6
        Q = np.zeros((self.N, self.N))
        Q[:3, :3] = sv * np.outer(gv, gv) + sw * np.outer(gw, gw) + np.diag([1e-8, 1e-8, 1e-8])
        if self._vision_sig is not None:
            tau = self.p.vision_correlation_s
            a = math.exp(-dt / tau) if tau > 0 else 0.0
            F[5:, 5:] = a * np.eye(3)
            Q[5:, 5:] = np.diag((1.0 - a * a) * self._vision_sig ** 2)
        nxt = self.x.copy()
        nxt[:3] = (nx, ny, th + w * dt)
        nxt[5:] = F[5:, 5:] @ self.x[5:]
        self.x = nxt
        self.P = F @ self.P @ F.T + Q

    # ------------------------------------------------------------------ updates
    def _update(self, z_minus_h: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ z_minus_h
        IKH = np.eye(self.N) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T  # Joseph form: stays symmetric positive definite
        self.P = 0.5 * (self.P + self.P.T)

    def update_scan(self, true_pose: np.ndarray, true_grid: GridMap, known: GridMap) -> None:
        """Cast a scan from the true pose on the true map (+ noise) and update against the known map."""
        p = self.p
        ox, oy = (float(v) for v in true_grid.origin)
        z = cast_rays(true_grid.occupancy, float(true_grid.resolution), ox, oy, float(true_pose[0]),
                      float(true_pose[1]), float(true_pose[2]), self.angles, p.lidar_range_m)
        z = z + p.lidar_sigma_m * self._rng.standard_normal(len(z))
        if p.scan_prior_map:
            # match against the map the run started with: cells sensed later entered the known map
            # through the estimated pose (and its error), so matching them would count the pose's
            # own error as evidence (the correlation a SLAM filter keeps, Thrun et al. 2005, Ch 10)
            if self._prior is None:
                self._prior = known
            known = self._prior
        kox, koy = (float(v) for v in known.origin)
        res = float(known.resolution)
        if p.divided_differences:
            # statistical linearisation over the pose's own spread (a divided-difference filter,
            # Noergaard, Poulsen and Ravn 2000): steps of one deviation (at least half a cell, so a
            # jagged wall's cell steps average out), the second differences as each beam's
            # linearisation variance
            sd_xy = math.sqrt(max(float(np.linalg.eigvalsh(self.P[:2, :2]).max()), 0.0))
            d, d_th = max(0.5 * res, sd_xy), max(0.5 * res / p.lidar_range_m, math.sqrt(max(float(self.P[2, 2]), 0.0)))
        else:
            d = 0.25 * res
            d_th = 0.5 * d
        r0, H3, D2 = _expected(known.occupancy, res, kox, koy, float(self.x[0]), float(self.x[1]),
                               float(self.x[2]), self.angles, p.lidar_range_m, d, d_th)
        inn = z - r0
        sr = p.lidar_inflation * p.lidar_sigma_m
        lin = (D2 ** 2).sum(axis=1) if p.divided_differences else np.zeros(len(z))
        var = np.einsum("ij,jk,ik->i", H3, self.P[:3, :3], H3) + sr ** 2 + lin
        ok = (np.abs(inn) <= p.gate_sigmas * np.sqrt(var)) & (r0 < p.lidar_range_m - 1e-9) & \
             (z < p.lidar_range_m - 3 * p.lidar_sigma_m) & np.isfinite(H3).all(axis=1)
        self.used_beams = int(ok.sum())
        if not ok.any():
            return
        H = np.zeros((self.used_beams, self.N))
        H[:, :3] = H3[ok]
        r2 = sr ** 2
        v = inn[ok]
        self._update(v, H, np.diag(r2 + lin[ok]))

    def update_pose(self, z: np.ndarray, sigma_xy_m: float, sigma_yaw_rad: float) -> None:
        """Update with an absolute pose measurement ``[x, y, yaw]`` (the localiser, the vision stand-in).

        With ``vision_correlation_s`` > 0 its error is the Gauss-Markov state (stationary deviation
        ``vision_inflation`` x the localiser's, started stationary at the first call) and only
        ``vision_floor_m`` is white; else the whole deviation is white."""
        p = self.p
        sx = max(p.vision_floor_m, p.vision_inflation * sigma_xy_m)
        sy = max(0.1 * p.vision_floor_m, p.vision_inflation * sigma_yaw_rad)
        H = np.zeros((3, self.N))
        H[:, :3] = np.eye(3)
        if p.vision_correlation_s > 0:
            if self._vision_sig is None:
                self._vision_sig = np.array([sx, sx, sy])
                self.P[5:, 5:] = np.diag(self._vision_sig ** 2)
            H[:, 5:] = np.eye(3)
            R = np.diag([p.vision_floor_m ** 2, p.vision_floor_m ** 2, (0.1 * p.vision_floor_m) ** 2])
        else:
            R = np.diag([sx ** 2, sx ** 2, sy ** 2])
        inn = np.asarray(z, dtype=np.float64) - H @ self.x
        inn[2] = (inn[2] + math.pi) % (2 * math.pi) - math.pi
        self._update(inn, H, R)

    # ------------------------------------------------------------------ bounds
    def pose_error_bound_m(self) -> float:
        """Radial position bound [m]: ``bound_sigmas`` x the deviation along the major axis, at least
        ``bound_floor_m``."""
        lam = float(np.linalg.eigvalsh(self.P[:2, :2]).max())
        return max(self.p.bound_floor_m, self.p.bound_sigmas * math.sqrt(max(lam, 0.0)))

    def yaw_error_bound_rad(self) -> float:
        """Heading bound [rad]: 3 deviations."""
        return 3.0 * math.sqrt(max(float(self.P[2, 2]), 0.0))

    def check(self, true_xy: np.ndarray) -> tuple[float, float]:
        """``(position error [m], bound [m])`` against the true position, appended with the position
        NEES ``e' P_xy^-1 e`` (chi-square with 2 degrees of freedom for a consistent filter,
        Bar-Shalom et al. 2001, Sec 5.4) to :attr:`history`."""
        e = self.x[:2] - np.asarray(true_xy, dtype=np.float64).reshape(2)
        err = float(math.hypot(e[0], e[1]))
        bound = self.pose_error_bound_m()
        try:
            nees = float(e @ np.linalg.solve(self.P[:2, :2], e))
        except np.linalg.LinAlgError:
            nees = math.inf
        self.history.append((err, bound, nees))
        return err, bound


ODOM_SIGMA_FLOOR = 0.05
"""The smallest white odometry deviation [fraction] :func:`ekf_for` gives (ours: the slip's per-period
deviation when larger; the bias is a state then, so the defaults' 15 % / 20 %, which had to cover it, are not needed)."""


def ekf_for(disturbances, base: EkfParams = EkfParams()) -> EkfParams:
    """``base`` told the disturbance bounds a robot knows of itself (as the safety filter is,
    :func:`~core.control.safety_filter.bounds_for`): the slip's per-run bias bounds (states) and
    per-period deviations (odometry's white deviation the slip's, at least :data:`ODOM_SIGMA_FLOOR`), and the localiser's error
    correlation time (then modelled as a state, with no inflation). ``disturbances`` None: ``base``."""
    if disturbances is None or not disturbances.pose.active:
        return base  # the EKF replaces only a noisy localiser
    a, pn = disturbances.actuation, disturbances.pose
    kw: dict = dict(slip_v_bias=max(base.slip_v_bias, float(a.v_bias)),
                    slip_omega_bias=max(base.slip_omega_bias, float(a.omega_bias)),
                    odom_v_sigma=max(ODOM_SIGMA_FLOOR, float(a.v_slip_sigma)),
                    odom_omega_sigma=max(ODOM_SIGMA_FLOOR, float(a.omega_slip_sigma)))
    if pn.active and pn.correlation_s > 0:
        kw.update(vision_correlation_s=float(pn.correlation_s), vision_inflation=1.0)
    return dataclasses.replace(base, **kw)
