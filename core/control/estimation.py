"""State estimation (paper Sec 4.6.1, strategy (a)): an extended Kalman filter that fuses wheel
odometry with LiDAR range scans against the known map and a noisier second pose sensor, and gives
the pose covariance the safety threshold grows with.

The paper proposes "EKF fusion of LiDAR and monocular vision, which reduces the ranging error to
+-0.8 cm and increases the safety threshold when the obstacle confidence is low". Ours, for the
simulation (:func:`core.control.simulate.simulate` with ``estimator=EkfParams(...)``):

* **State** ``[x, y, theta]``, covariance ``P``.
* **Predict** with wheel odometry: the command at the wheels (the ground speed differs by the
  slip), the closed-form arc; process noise ``(odom_v_sigma v)^2`` and ``(odom_omega_sigma omega)^2``
  (plus a small floor) through the motion Jacobian.
* **Update with a scan**: ``beams`` rays from the *true* pose on the *true* map (every static
  obstacle square, unknown cells included; movers and small obstacles are not cast), each range
  plus Gaussian noise of ``lidar_sigma_m``; the expected ranges are cast on the robot's *known*
  map from the estimate, their Jacobian by finite differences of the cast. A beam whose innovation
  exceeds ``gate_sigmas`` of its predicted deviation is dropped (an obstacle the map does not
  hold, or a beam that grazes a corner), as are beams at maximum range.
* **Update with the second sensor** (the vision stand-in): the pose the simulation's localiser
  reports (:class:`~core.control.disturbances.PoseNoise`, its error correlated over about a second),
  with a standard deviation ``vision_inflation`` times the localiser's (the inflation pays for the
  correlation the filter does not model).

Rays are cast exactly through the grid (Amanatides-Woo traversal) in one numba kernel.
:meth:`Ekf.pose_error_bound_m` is the radial bound the safety filter uses: the 99.7 % quantile of
a two-dimensional Gaussian along the covariance's major axis (3.44 standard deviations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..grid import GridMap
from ..params import param, validate_params

__all__ = ["EkfParams", "Ekf", "cast_rays"]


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
def _expected(occ, res, ox, oy, x, y, th, angles, max_r, d):
    """Expected ranges at the estimate and their Jacobian ``(B, 3)`` by central differences."""
    n = angles.shape[0]
    r0 = cast_rays(occ, res, ox, oy, x, y, th, angles, max_r)
    H = np.empty((n, 3))
    rxp = cast_rays(occ, res, ox, oy, x + d, y, th, angles, max_r)
    rxm = cast_rays(occ, res, ox, oy, x - d, y, th, angles, max_r)
    ryp = cast_rays(occ, res, ox, oy, x, y + d, th, angles, max_r)
    rym = cast_rays(occ, res, ox, oy, x, y - d, th, angles, max_r)
    dt = d * 0.5
    rtp = cast_rays(occ, res, ox, oy, x, y, th + dt, angles, max_r)
    rtm = cast_rays(occ, res, ox, oy, x, y, th - dt, angles, max_r)
    for i in range(n):
        H[i, 0] = (rxp[i] - rxm[i]) / (2 * d)
        H[i, 1] = (ryp[i] - rym[i]) / (2 * d)
        H[i, 2] = (rtp[i] - rtm[i]) / (2 * dt)
    return r0, H


class Ekf:
    """The filter of one run (mutable)."""

    def __init__(self, params: EkfParams, x0: np.ndarray, *, sigma_xy_m: float = 0.02, sigma_yaw_rad: float = 0.01,
                 seed: int = 0) -> None:
        self.p = params
        self.x = np.asarray(x0, dtype=np.float64).reshape(3).copy()
        self.P = np.diag([sigma_xy_m ** 2, sigma_xy_m ** 2, sigma_yaw_rad ** 2])
        self.angles = np.linspace(-math.pi, math.pi, params.beams, endpoint=False)
        self._rng = np.random.default_rng([int(seed), 77])
        self.used_beams = 0
        """Beams the last scan update kept (after the gate)."""

    # ------------------------------------------------------------------ predict
    def predict(self, v: float, w: float, dt: float) -> None:
        x, y, th = self.x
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
        F = np.array([[1.0, 0.0, jx], [0.0, 1.0, jy], [0.0, 0.0, 1.0]])
        sv = (self.p.odom_v_sigma * abs(v)) ** 2 + 1e-6
        sw = (self.p.odom_omega_sigma * abs(w)) ** 2 + 1e-6
        Q = sv * np.outer(gv, gv) + sw * np.outer(gw, gw) + np.diag([1e-8, 1e-8, 1e-8])
        self.x = np.array([nx, ny, th + w * dt])
        self.P = F @ self.P @ F.T + Q

    # ------------------------------------------------------------------ updates
    def _update(self, z_minus_h: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ z_minus_h
        IKH = np.eye(3) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T  # Joseph form: stays symmetric positive definite

    def update_scan(self, true_pose: np.ndarray, true_grid: GridMap, known: GridMap) -> None:
        """Cast a scan from the true pose on the true map (+ noise) and update against the known map."""
        p = self.p
        ox, oy = (float(v) for v in true_grid.origin)
        z = cast_rays(true_grid.occupancy, float(true_grid.resolution), ox, oy, float(true_pose[0]),
                      float(true_pose[1]), float(true_pose[2]), self.angles, p.lidar_range_m)
        z = z + p.lidar_sigma_m * self._rng.standard_normal(len(z))
        kox, koy = (float(v) for v in known.origin)
        d = 0.25 * float(known.resolution)
        r0, H = _expected(known.occupancy, float(known.resolution), kox, koy, float(self.x[0]), float(self.x[1]),
                          float(self.x[2]), self.angles, p.lidar_range_m, d)
        inn = z - r0
        sr = p.lidar_inflation * p.lidar_sigma_m
        var = np.einsum("ij,jk,ik->i", H, self.P, H) + sr ** 2
        ok = (np.abs(inn) <= p.gate_sigmas * np.sqrt(var)) & (r0 < p.lidar_range_m - 1e-9) & \
             (z < p.lidar_range_m - 3 * p.lidar_sigma_m) & np.isfinite(H).all(axis=1)
        self.used_beams = int(ok.sum())
        if not ok.any():
            return
        self._update(inn[ok], H[ok], np.eye(int(ok.sum())) * sr ** 2)

    def update_pose(self, z: np.ndarray, sigma_xy_m: float, sigma_yaw_rad: float) -> None:
        """Update with an absolute pose measurement ``[x, y, yaw]``."""
        sx = max(self.p.vision_floor_m, self.p.vision_inflation * sigma_xy_m)
        sy = max(0.1 * self.p.vision_floor_m, self.p.vision_inflation * sigma_yaw_rad)
        inn = np.asarray(z, dtype=np.float64) - self.x
        inn[2] = (inn[2] + math.pi) % (2 * math.pi) - math.pi
        self._update(inn, np.eye(3), np.diag([sx ** 2, sx ** 2, sy ** 2]))

    # ------------------------------------------------------------------ bounds
    def pose_error_bound_m(self) -> float:
        """Radial position bound [m]: ``bound_sigmas`` x the deviation along the major axis, at least
        ``bound_floor_m``."""
        lam = float(np.linalg.eigvalsh(self.P[:2, :2]).max())
        return max(self.p.bound_floor_m, self.p.bound_sigmas * math.sqrt(max(lam, 0.0)))

    def yaw_error_bound_rad(self) -> float:
        """Heading bound [rad]: 3 deviations."""
        return 3.0 * math.sqrt(max(float(self.P[2, 2]), 0.0))
