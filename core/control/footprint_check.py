"""Tracking a rectangular robot: the oriented footprint polygon in the DWA, its safety filter and
the simulator's collision test.

The disc code of :mod:`core.control.dwa` and :mod:`core.control.safety_filter` measures the
clearance of the robot's *centre*. For a convex footprint (:class:`core.footprint.Footprint`, the
rotation centre inside it) with inscribed radius ``r`` and circumscribed radius ``R`` about the
rotation centre, the polygon's clearance ``c_P`` at a pose and the centre's clearance ``c`` satisfy

    c - R  <=  c_P  <=  c - r

(the polygon holds the disc of radius ``r`` and lies in the disc of radius ``R``). So:

* **Pre-filter** (:func:`stand_in`): the disc DWA run with radius ``r`` refuses only rollouts whose
  polygon clearance is certainly below the bar (``c < r + bar`` gives ``c_P < bar``); it never
  refuses a rollout the polygon would accept. Its cost terms stay the centre's.
* **Decision** (:func:`pick_polygon`): the DWA's admissible candidates, cheapest first, are checked
  with the polygon itself until one passes: every pose of the rollout (and its braking tail) and of
  the safety filter's backup manoeuvre, at most ``step`` apart in the displacement of any body point
  (``|translation| + R |rotation|``), keeps the bar by the **exact** polygon clearance to the known
  map's obstacle squares (:func:`poly_static_clearance`, the separating-axis distance of
  :func:`core.clearance.polygon.polygon_box_distance`; the map's edge counts as an obstacle) and to
  the movers' discs (:func:`poly_point_distance`), less ``step / 2`` for the motion between two poses
  (a body point there is within ``step / 2`` of where it is at the nearer pose). A pose far from
  everything is settled by the centre field's lower bound ``c - R``.
* **The filter's tube** (the worst case of slip and pose error, :mod:`core.control.safety_filter`)
  bounds the centre's displacement; the polygon's body points move by at most that plus ``R`` times
  the heading error bound, which the polygon check adds.
* **Turning in place** (``v = 0``): the manoeuvre turns by ``|omega| dt`` and then decelerates at
  ``alpha`` per period, and the polygon is checked over that whole sweep of headings (not only the
  circumscribed disc).

**Collisions** (:class:`PolygonContacts`): the simulator measures the polygon at the true pose
against the true world: the true map's squares (exact), the small obstacles' discs and the movers'
discs (exact point-to-polygon distance). Between two checks the pose moves on its arc; the clearance
is Lipschitz in the parameter with the largest body-point displacement plus the mover's motion, so
a stretch is halved until its bound proves it free or its motion is below ``tol_m`` (the samples
decide).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numba import njit

from ..clearance.field import _clearance3
from ..clearance.polygon import pose_vertices, poses_clearance_m
from ..clearance.squares import point_segment_distance
from .footprint_bounds import clearance_at_least, cover_array, poly_static_clearance
from .robot import RobotParams
from .safety_filter import braking_pieces

__all__ = ["stand_in", "decide", "poly_point_distance", "poly_static_clearance", "rollout_clear", "manoeuvre_slack",
           "pick_polygon", "PolygonContacts", "polygon_step_m", "blocked_by_new"]


def polygon_step_m(params) -> float:
    """Largest body-point displacement [m] between two poses the polygon checks measure: the DWA's
    ``hard_margin_m`` twice (so the ``step / 2`` allowance stays within the hard margin), at most its
    ``check_step_m``, at least 5 mm."""
    return max(0.005, min(params.check_step_m, 2.0 * params.hard_margin_m))


def stand_in(robot: RobotParams) -> RobotParams:
    """The disc the DWA's centre checks run with for a rectangular ``robot``: its inscribed radius
    (a necessary condition: see the module doc), the same limits and margin."""
    return replace(robot, radius_m=robot.inscribed_radius_m, length_m=None, width_m=None, offset_m=0.0)


@njit(cache=True)
def poly_point_distance(pv, px, py):
    """Exact distance [m] from the point ``(px, py)`` to the convex counter-clockwise polygon ``pv``
    ``(n, 2)``; 0 inside or on it."""
    n = pv.shape[0]
    inside = True
    best = math.inf
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        ax, ay, bx, by = pv[i, 0], pv[i, 1], pv[j, 0], pv[j, 1]
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0.0:
            inside = False
        d = point_segment_distance(px, py, ax, ay, bx, by)
        if d < best:
            best = d
    return 0.0 if inside else best


@njit(cache=True)
def _movers_gap(pv, t, movers, growth, s_any, t0):
    """Smallest distance [m] from the posed polygon ``pv`` to the movers at time ``t``: each at its
    constant-velocity prediction grown by ``growth t`` and where it is now (the DWA's two discs,
    ``s_any < 0``), or where it may be moving at ``s_any`` in any direction from where it was seen
    ``t0`` ago (the safety filter's disc)."""
    best = math.inf
    for k in range(movers.shape[0]):
        if s_any >= 0.0:
            d = poly_point_distance(pv, movers[k, 0], movers[k, 1]) - movers[k, 4] - s_any * (t0 + t)
        else:
            d = poly_point_distance(pv, movers[k, 0] + movers[k, 2] * t, movers[k, 1] + movers[k, 3] * t) \
                - movers[k, 4] - growth * t
            d = min(d, poly_point_distance(pv, movers[k, 0], movers[k, 1]) - movers[k, 4])
        if d < best:
            best = d
    return best


@njit(cache=True)
def _arc_pose(x0, y0, th0, s, kappa):
    phi = kappa * s
    if abs(phi) < 1e-6:
        f = 1.0 - phi * phi / 6.0
        g = phi / 2.0 - phi * phi * phi / 24.0
    else:
        f = math.sin(phi) / phi
        g = (1.0 - math.cos(phi)) / phi
    c0, s0 = math.cos(th0), math.sin(th0)
    return x0 + s * (c0 * f - s0 * g), y0 + s * (s0 * f + c0 * g), th0 + phi


@njit(cache=True)
def rollout_clear(vb, r_circ, cov, c0, c0cap, x0, y0, th0, v, om, horizon, tail, a_brake, fa, movers, growth, bar,
                  step):
    """True when the DWA rollout ``(v, om)`` held for ``horizon`` from ``(x0, y0, th0)`` (then, with
    ``tail``, braking at ``a_brake`` along the same curvature) keeps ``bar`` [m] with the polygon:
    poses at most ``step`` apart in body-point displacement, each measured exactly (static and the
    DWA's mover discs) less ``step / 2``. Sphere tracing: the polygon's clearance is 1-Lipschitz in
    body-point displacement, so a pose with static clearance ``c`` proves the next ``c - bar - step / 2``
    of displacement; the poses there skip the static measurement. Likewise the movers: their gap
    falls by at most the body-point displacement plus ``(mover speed + growth)`` times the time, so
    a measured gap ``g`` proves the poses until that budget reaches ``g - bar - step / 2`` (the answer
    is the one of measuring every pose). ``c0`` is the static clearance at
    the start pose capped at ``c0cap`` (:func:`poly_static_clearance`; ``c0cap < 0``: not known).
    The static clearance is tested with :func:`~core.control.footprint_bounds.clearance_at_least`."""
    disp = (abs(v) + r_circ * abs(om)) * horizon
    n = max(1, int(math.ceil(disp / step - 1e-12)))
    need = bar + 0.5 * step
    cap = need + 0.25
    # cheap refusals first: a rollout that fails usually fails where it ends (horizon, braking tail),
    # the same tests as the walk below makes there
    if abs(v) > 1e-12:
        ex, ey, eth = _arc_pose(x0, y0, th0, v * horizon, om / v)
        if clearance_at_least(vb, r_circ, cov, ex, ey, eth, fa, need, need) < need:
            return False
        if movers.shape[0] > 0 and _movers_gap(pose_vertices(vb, ex, ey, eth), horizon, movers, growth, -1.0,
                                               0.0) < need:
            return False
        if tail:
            fx, fy, fth = _arc_pose(ex, ey, eth, v * v / (2.0 * a_brake), om / v)
            if clearance_at_least(vb, r_circ, cov, fx, fy, fth, fa, need, need) < need:
                return False
            if movers.shape[0] > 0 and _movers_gap(pose_vertices(vb, fx, fy, fth), horizon + v / a_brake, movers,
                                                   growth, -1.0, 0.0) < need:
                return False
    proven = -1.0  # body-point displacement up to which the static clearance is proven >= need
    mv_rate = growth  # the fastest a mover's gap closes by its own motion [m/s]
    for q in range(movers.shape[0]):
        mv_rate = max(mv_rate, math.hypot(movers[q, 2], movers[q, 3]) + growth)
    m_slack, m_dk, m_t = -1.0, 0.0, 0.0  # the movers' excess over need at the last measured pose
    for k in range(0, n + 1):
        t = horizon * k / n
        dk = disp * k / n
        if abs(v) > 1e-12:
            x, y, th = _arc_pose(x0, y0, th0, v * t, om / v)
        else:
            x, y, th = x0, y0, th0 + om * t
        if movers.shape[0] > 0 and m_slack - (dk - m_dk) - mv_rate * (t - m_t) < 0.0:
            g = _movers_gap(pose_vertices(vb, x, y, th), t, movers, growth, -1.0, 0.0)
            if g < need:
                return False
            m_slack, m_dk, m_t = g - need, dk, t
        if dk > proven:
            if k == 0 and cap <= c0cap:
                c = min(c0, cap)
            else:
                c = clearance_at_least(vb, r_circ, cov, x, y, th, fa, need, cap)
            if c < need:
                return False
            proven = dk + (c - need)
    if tail and abs(v) > 1e-12:
        ex, ey, eth = _arc_pose(x0, y0, th0, v * horizon, om / v)
        L = v * v / (2.0 * a_brake)
        kappa = om / v
        rate = 1.0 + r_circ * abs(kappa)
        nt = max(1, int(math.ceil(L * rate / step - 1e-12)))
        for j in range(1, nt + 1):
            sj = L * j / nt
            dk = disp + rate * sj
            disc = v * v - 2.0 * a_brake * sj
            tj = (v - math.sqrt(max(disc, 0.0))) / a_brake
            x, y, th = _arc_pose(ex, ey, eth, sj, kappa)
            tt = horizon + tj
            if movers.shape[0] > 0 and m_slack - (dk - m_dk) - mv_rate * (tt - m_t) < 0.0:
                g = _movers_gap(pose_vertices(vb, x, y, th), tt, movers, growth, -1.0, 0.0)
                if g < need:
                    return False
                m_slack, m_dk, m_t = g - need, dk, tt
            if dk > proven:
                c = clearance_at_least(vb, r_circ, cov, x, y, th, fa, need, cap)
                if c < need:
                    return False
                proven = dk + (c - need)
    return True


@njit(cache=True)
def manoeuvre_slack(vb, r_circ, cov, c0, c0cap, x0, y0, th0, v, om, dt, a_brake, alpha, fa, movers, t0, e_pred, yaw_pred, pose_e,
                    yaw_pose, bv, bw, k_sv, k_sw, margin_s, range_e, margin_m, s_mover, mover_e, blind, travel0,
                    rest, step):
    """The polygon's slack [m] along the safety filter's backup manoeuvre of ``(v, om)`` (>= 0:
    safe), the arguments as :func:`core.control.safety_filter.command_slack`'s with ``radius`` 0 (the
    polygon's own clearance is measured) plus ``alpha`` (angular braking, for a turn in place) and
    ``step`` (body-point displacement between two measured poses). Each pose keeps the static bar
    ``margin_s + range_e`` and the movers' ``margin_m + mover_e`` beyond the tube and ``R`` times the
    heading error bound; where the manoeuvre ends it keeps ``rest`` more, and a robot already inside
    the barrier may only end up better off (as the disc filter).

    Only the sign is exact (the callers ask ``>= 0``): the static clearance away from the start pose is
    tested with :func:`~core.control.footprint_bounds.clearance_at_least`, and the end pose is probed
    first, with the looser test of the pose alone (without the allowance for the motion to it): a
    failure there is a failure of the whole walk. ``c0`` is the static clearance at the start pose
    capped at ``c0cap`` (``c0cap < 0``: not known)."""
    bar_s = margin_s + range_e
    bar_m = margin_m + mover_e
    half = 0.5 * step
    if abs(v) <= 1e-12:
        if abs(om) <= 1e-12 and travel0 <= 1e-12:
            return math.inf  # nothing moves: drives into nothing
        # a turn in place: |om| for dt, then braking at alpha per period
        sweep = abs(om) * dt
        wj = abs(om) - alpha * dt
        t_end = dt
        while wj > 1e-12:
            sweep += wj * dt
            wj -= alpha * dt
            t_end += dt
        sgn = 1.0 if om >= 0.0 else -1.0
        dth_err = yaw_pred + yaw_pose + bw * sweep + k_sw * sweep
        extra = e_pred + pose_e + r_circ * dth_err
        n = max(1, int(math.ceil(r_circ * sweep / step - 1e-12)))
        worst = math.inf
        f_int = 0.0
        f_end = rest
        cap = bar_s + extra + rest + half + 1.0
        for q in range(n + 2):  # the start, a probe of the end pose alone, then the walk
            k = 0 if q == 0 else (n if q == 1 else q - 1)
            hw = 0.0 if q == 1 else half  # the allowance for the motion from the previous pose
            th = th0 + sgn * sweep * k / n
            pv = pose_vertices(vb, x0, y0, th)
            if k == 0:
                raw = (min(c0, cap) if cap <= c0cap else poly_static_clearance(vb, r_circ, x0, y0, th, fa, cap)) \
                    - extra - half
            else:  # only whether e >= 0 matters: the bounds settle most poses (exact near the threshold)
                need_k = extra + hw + max(bar_s + (f_end if k == n else f_int), 0.0)
                raw = clearance_at_least(vb, r_circ, cov, x0, y0, th, fa, need_k, cap) - extra - hw
            e = raw - bar_s
            if k == 0:  # a robot inside the barrier may only end up better off (as the disc filter)
                f_int = min(0.0, e - 0.002)
                f_end = min(rest, e + 0.002)
            e = min(e - (f_end if k == n else f_int), raw)  # never a contact, whatever the barrier
            if movers.shape[0] > 0:
                em = _movers_gap(pv, t_end * k / n, movers, 0.0, s_mover, t0) - bar_m - extra + pose_e - hw \
                    - (0.0 if q == 1 else s_mover * t_end / n)
                e = min(e, em)
            worst = min(worst, e)
            if worst < 0.0:
                return worst
        return worst
    kappa = om / v
    ak = abs(kappa)
    # the pieces of the manoeuvre: period j at speed v_j from arc length sp[j]
    sp, sv, s2v, s2w, L, acc_v, acc_w, n_used = braking_pieces(v, kappa, a_brake, dt)
    nw_end = k_sw * math.sqrt(acc_w)
    dth_max = yaw_pred + yaw_pose + nw_end + bw * ak * L  # heading error bound over the manoeuvre
    rot = r_circ * dth_max
    n = max(1, int(math.ceil(L * (1.0 + r_circ * ak) / step - 1e-12)))
    worst = math.inf
    f_int = 0.0
    f_end = rest
    # sphere tracing: the static excess falls by at most ``rate`` per metre of arc (body points move
    # 1 + R |kappa| per metre, the tube grows by at most g_s, as the disc filter's bound)
    g_s = bv + k_sv + yaw_pred + nw_end + L * ak * (k_sw + bw) + yaw_pose
    rate = 1.0 + r_circ * ak + g_s
    proven = -1.0
    if blind > 0.0:  # the blind range first: it needs no pose
        tube_end = (e_pred + bv * L + k_sv * math.sqrt(acc_v) + L * (yaw_pred + nw_end + yaw_pose)
                    + 0.5 * bw * ak * L * L + pose_e)
        worst = min(worst, blind - r_circ - margin_s - v * dt - (travel0 + L + tube_end))
        if worst < 0.0:
            return worst
    for q in range(n + 2):  # the start, a probe of the end pose alone, then the walk
        k = 0 if q == 0 else (n if q == 1 else q - 1)
        hw = 0.0 if q == 1 else half  # the allowance for the motion from the previous pose
        sig = L * k / n
        j = 0
        while j < n_used - 1 and sig >= sp[j + 1]:
            j += 1
        u = sig - sp[j]
        tau = j * dt + u / sv[j]
        # the tube at the next sample (it only grows): covers the stretch from the previous one
        along = bv * sig + k_sv * math.sqrt(s2v[j] + u * u)
        nw = k_sw * math.sqrt(s2w[j] + (kappa * u) ** 2)
        tube_m = e_pred + along + sig * (yaw_pred + nw) + 0.5 * bw * ak * sig * sig
        tube_s = tube_m + pose_e + sig * yaw_pose
        x, y, th = _arc_pose(x0, y0, th0, sig, kappa)
        if k == 0 or k == n or sig > proven:
            cap = bar_s + tube_s + rot + rest + half + 0.5
            if k == 0:
                raw = (min(c0, cap) if cap <= c0cap else poly_static_clearance(vb, r_circ, x, y, th, fa, cap)) \
                    - (tube_s + rot + half)
            else:  # only whether e >= 0 matters: the bounds settle most poses (exact near the threshold)
                need_k = tube_s + rot + hw + max(bar_s + (f_end if k == n else f_int), 0.0)
                raw = clearance_at_least(vb, r_circ, cov, x, y, th, fa, need_k, cap) - (tube_s + rot + hw)
            e = raw - bar_s
            if k == 0:  # a robot inside the barrier may only end up better off (as the disc filter)
                f_int = min(0.0, e - 0.002)
                f_end = min(rest, e + 0.002)
            e = min(e - (f_end if k == n else f_int), raw)  # never a contact, whatever the barrier
            if e > 0.0 and q != 1:
                proven = sig + e / rate
        else:
            e = 0.0  # proven >= 0 by the last measured pose (the static part; the movers below)
        if movers.shape[0] > 0 and q == 1:  # the end pose's movers (the walk in time below does the rest)
            em = _movers_gap(pose_vertices(vb, x, y, th), tau, movers, 0.0, s_mover, t0) - (bar_m + tube_m + rot)
            e = min(e, em)
        worst = min(worst, e)
        if worst < 0.0:
            return worst
        if q == 1 and movers.shape[0] > 0:
            em = _movers_walk(vb, r_circ, x0, y0, th0, kappa, sp, sv, s2v, s2w, n_used, dt, movers, s_mover, t0,
                              bar_m + rot, e_pred, bv, k_sv, k_sw, yaw_pred, bw, g_s, step)
            worst = min(worst, em)
            if worst < 0.0:
                return worst
    return worst


@njit(cache=True)
def _movers_walk(vb, r_circ, x0, y0, th0, kappa, sp, sv, s2v, s2w, n_used, dt, movers, s_mover, t0, bar, e_pred, bv,
                 k_sv, k_sw, yaw_pred, bw, g_s, step):
    """The movers' part of :func:`manoeuvre_slack` along the braking manoeuvre (the pieces of
    :func:`~core.control.safety_filter.braking_pieces`), walked in time by sphere tracing: the excess
    ``em`` (the polygon's gap to each mover's worst-case disc, less ``bar`` and the slip tube) falls
    at most at ``sv_j (1 + R |kappa|) + s_mover + g_s sv_j`` per second in period ``j`` (body points,
    the mover's disc, the tube; the speeds only fall), so a time with excess ``em`` proves the next
    ``em / rate`` seconds. Steps shorter than ``step / rate`` are not taken: a time with ``em < step``
    is a failure (the check is conservative by ``step`` [m]). The smallest excess met (negative: the
    first failure)."""
    ak = abs(kappa)
    t_end = n_used * dt
    tau = 0.0
    worst = math.inf
    while True:
        j = min(int(tau / dt), n_used - 1)
        u = min(sv[j] * (tau - j * dt), sv[j] * dt)
        sig = sp[j] + u
        along = bv * sig + k_sv * math.sqrt(s2v[j] + u * u)
        nw = k_sw * math.sqrt(s2w[j] + (kappa * u) ** 2)
        tube_m = e_pred + along + sig * (yaw_pred + nw) + 0.5 * bw * ak * sig * sig
        x, y, th = _arc_pose(x0, y0, th0, sig, kappa)
        em = _movers_gap(pose_vertices(vb, x, y, th), tau, movers, 0.0, s_mover, t0) - (bar + tube_m)
        if tau >= t_end:
            return min(worst, em)
        if em < step:
            return min(worst, em - step)
        worst = min(worst, em)
        rate = sv[j] * (1.0 + r_circ * ak + g_s) + s_mover
        tau = min(tau + em / rate, t_end)


def pick_polygon(order: np.ndarray, vs: np.ndarray, ws: np.ndarray, *, x0: float, y0: float, th0: float,
                 robot: RobotParams, params, fa: tuple, movers: np.ndarray, bar: float, ctx=None,
                 safety_filter: bool = True) -> tuple[int, np.ndarray, np.ndarray]:
    """The first command of ``order`` (indices into ``vs``/``ws``, cheapest first) whose rollout keeps
    ``bar`` [m] with the polygon (:func:`rollout_clear`) and, with ``safety_filter``, whose backup
    manoeuvre is safe for the polygon (:func:`manoeuvre_slack`), or -1. Also ``(S,)`` int8 filter
    flags (1 safe, 0 not, -1 not checked or refused by the rollout check) and ``(S,)`` bool: refused
    by the polygon's rollout check. The filter is asked first; a candidate it refuses is rolled out
    only when no candidate passes (so with a pick, some the filter refused may be rollout-unsafe too
    and still count as admissible)."""
    from .safety_filter import FilterContext

    fp = robot.footprint
    assert fp is not None
    vb = np.ascontiguousarray(fp.vertices_m)
    r_circ = fp.circumscribed_radius_m
    step = polygon_step_m(params)
    flags = np.full(len(vs), -1, np.int8)
    refused = np.zeros(len(vs), bool)
    mv = np.ascontiguousarray(np.asarray(movers, np.float64).reshape(-1, 5))
    fpar = params.filter
    c = ctx if ctx is not None else FilterContext()
    mvf = mv if c.movers is None else np.ascontiguousarray(np.asarray(c.movers, np.float64).reshape(-1, 5))
    pose_e = fpar.pose_error_m if c.pose_error_m is None else float(c.pose_error_m)
    yaw_e = fpar.yaw_error_rad if c.yaw_error_rad is None else float(c.yaw_error_rad)
    i = _pick(np.ascontiguousarray(order, np.int64), np.ascontiguousarray(vs, np.float64),
              np.ascontiguousarray(ws, np.float64), flags, refused, vb, r_circ, cover_array(vb), float(x0), float(y0), float(th0),
              params.horizon_s, params.braking_tail, robot.accel_mps2, fa, mv, params.mover_growth_mps, float(bar), step,
              bool(safety_filter), params.dt_s, robot.alpha_radps2, mvf, float(c.t0_s), float(c.tube_m),
              float(c.yaw_rad), pose_e, yaw_e, fpar.v_slip, fpar.omega_slip, fpar.sigmas * fpar.v_slip_sigma,
              fpar.sigmas * fpar.omega_slip_sigma, fpar.margin_m, fpar.range_error_m, fpar.mover_margin_m,
              fpar.mover_speed_mps, fpar.mover_error_m, fpar.blind_range_m, float(c.travel_m), fpar.rest_margin_m)
    return int(i), flags, refused


@njit(cache=True)
def _pick(order, vs, ws, flags, refused, vb, r_circ, cov, x0, y0, th0, horizon, tail, a_brake, fa, mv, growth, bar, step,
          use_filter, dt, alpha, mvf, t0, e_pred, yaw_pred, pose_e, yaw_pose, bv, bw, k_sv, k_sw, margin_s, range_e,
          margin_m, s_mover, mover_e, blind, travel0, rest):
    # the start pose's static clearance, once for every candidate (capped above what they ask of it
    # unless a manoeuvre's heading error bound exceeds half a radian)
    c0cap = max(bar + step + 0.25, margin_s + range_e + e_pred + pose_e + r_circ * (yaw_pred + yaw_pose + 0.5) + rest
                + step + 0.5)
    c0 = poly_static_clearance(vb, r_circ, x0, y0, th0, fa, c0cap)
    # the filter's manoeuvre first (it refuses most of what it refuses cheaply, where a rollout that
    # passes costs its whole walk); the pick is the same either way
    for q in range(order.shape[0]):
        i = order[q]
        if use_filter:
            sl = manoeuvre_slack(vb, r_circ, cov, c0, c0cap, x0, y0, th0, vs[i], ws[i], dt, a_brake, alpha, fa, mvf, t0,
                                 e_pred, yaw_pred, pose_e, yaw_pose, bv, bw, k_sv, k_sw, margin_s, range_e, margin_m,
                                 s_mover, mover_e, blind, travel0, rest, step)
            if sl < 0.0:
                flags[i] = 0
                continue
        if not rollout_clear(vb, r_circ, cov, c0, c0cap, x0, y0, th0, vs[i], ws[i], horizon, tail, a_brake, fa, mv,
                             growth, bar, step):
            refused[i] = True
            continue
        if use_filter:
            flags[i] = 1
        return i
    # nothing passes: the rollouts of what the filter refused decide what stays admissible (as when
    # every candidate is rolled out first)
    for q in range(order.shape[0]):
        i = order[q]
        if flags[i] == 0 and not rollout_clear(vb, r_circ, cov, c0, c0cap, x0, y0, th0, vs[i], ws[i], horizon, tail,
                                               a_brake, fa, mv, growth, bar, step):
            refused[i] = True
            flags[i] = -1
    return -1


def decide(adm: np.ndarray, cost: np.ndarray, vs: np.ndarray, ws: np.ndarray, *, state, robot: RobotParams, params,
           fa: tuple, movers: np.ndarray, bar: float, ctx=None) -> tuple[int, np.ndarray, bool]:
    """The DWA's decision for a polygon robot: :func:`pick_polygon` over the admissible candidates
    of the centre checks, cheapest first; the ones the polygon's rollout check refuses are marked
    inadmissible in ``adm`` and ``cost`` (in place). ``(best or -1, filter flags, filter_stop)``."""
    cand = np.flatnonzero(adm)
    order = cand[np.argsort(cost[cand], kind="stable")]
    best, flags, refused = pick_polygon(order, vs, ws, x0=state.x_m, y0=state.y_m, th0=state.yaw_rad, robot=robot,
                                        params=params, fa=fa, movers=movers, bar=bar, ctx=ctx,
                                        safety_filter=params.safety_filter)
    adm[refused] = False
    cost[refused] = math.inf
    return best, flags, bool(params.safety_filter and best < 0 and adm.any())


def polygon_now(robot: RobotParams, x: float, y: float, yaw: float, fa: tuple, movers: np.ndarray) -> float:
    """The polygon's clearance [m] now (static, exact, and to the movers' current discs), capped at
    the centre's static clearance less the inscribed radius: the polygon's never exceeds that when
    the centre's is exact (the field's exact reach; elsewhere no cap), so the value is the exact one
    and the scan of the squares stays near the robot."""
    fp = robot.footprint
    assert fp is not None
    vb = np.ascontiguousarray(fp.vertices_m)
    est, _lo, exact = _clearance3(x, y, fa, math.inf)
    cap = max(0.0, est - fp.inscribed_radius_m) + 1e-9 if exact else math.inf
    c = poly_static_clearance(vb, fp.circumscribed_radius_m, x, y, yaw, fa, cap)
    mv = np.ascontiguousarray(np.asarray(movers, np.float64).reshape(-1, 5))
    if len(mv):
        c = min(c, _movers_gap(pose_vertices(vb, x, y, yaw), 0.0, mv, 0.0, -1.0, 0.0))
    return float(c)


def rotation_clear(robot: RobotParams, x: float, y: float, yaw: float, omega: float, dt: float, fa: tuple,
                   movers: np.ndarray, *, margin_m: float, step_m: float) -> bool:
    """Does turning in place at ``omega`` for ``dt`` and braking at the angular limit keep
    ``margin_m`` with the polygon from the known map and the movers (each assumed to move at the
    filter's default worst-case speed is not asked here: their current discs)? For the tracker's
    in-place recovery turn."""
    fp = robot.footprint
    assert fp is not None
    vb = np.ascontiguousarray(fp.vertices_m)
    mv = np.ascontiguousarray(np.asarray(movers, np.float64).reshape(-1, 5))
    sl = manoeuvre_slack(vb, fp.circumscribed_radius_m, cover_array(vb), 0.0, -1.0, x, y, yaw, 0.0, float(omega), dt, robot.accel_mps2,
                         robot.alpha_radps2, fa, mv, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                         float(margin_m), 0.0, float(margin_m), 0.0, 0.0, 0.0, 0.0, 0.0, float(step_m))
    return bool(sl >= 0.0)


# ------------------------------------------------------------------------------ the simulator's contacts
class PolygonContacts:
    """The simulator's exact collision test for a polygon robot against the true world (see the
    module doc): clearances [m] of the polygon at true poses, 0 where it touches."""

    def __init__(self, world, robot: RobotParams) -> None:
        fp = robot.footprint
        assert fp is not None
        self.world, self.fp = world, fp
        self.vb = np.ascontiguousarray(fp.vertices_m)
        self.r_circ = fp.circumscribed_radius_m

    def static(self, poses: np.ndarray) -> np.ndarray:
        """``(M,)`` exact clearance [m] of the polygon at grid-frame poses ``(M, 3)`` to the true map's
        obstacle squares and the small obstacles' discs."""
        p = np.asarray(poses, np.float64).reshape(-1, 3)
        out = poses_clearance_m(self.world.true_grid, self.fp, p)
        so = self.world.small_obstacles
        for k in range(len(p)):
            if len(so):
                pv = pose_vertices(self.vb, p[k, 0], p[k, 1], p[k, 2])
                for x, y, r in so:
                    out[k] = min(out[k], poly_point_distance(pv, x, y) - r)
        return out

    def movers(self, pose: np.ndarray, positions: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """``(K,)`` exact distance [m] from the polygon at ``pose`` to each mover's disc."""
        if not len(radii):
            return np.zeros(0)
        pv = pose_vertices(self.vb, float(pose[0]), float(pose[1]), float(pose[2]))
        return np.array([poly_point_distance(pv, float(q[0]), float(q[1])) for q in positions]) - radii

    def between(self, a_pose: np.ndarray, v: float, w: float, h: float, c_a: float, c_b: float,
                movers_a: np.ndarray, movers_b: np.ndarray, radii: np.ndarray,
                tol_m: float = 1e-3) -> tuple[float | None, float, float]:
        """The polygon's version of :func:`core.control.exact_cover._between` (contact: clearance
        below 1e-9 m, i.e. the polygon touches): ``(u, cs, cm)`` of the first contact found on the arc from ``a_pose`` for ``h``
        seconds with the movers moving linearly, or ``(None, inf, inf)`` when the stretch is free.
        A body point moves at most ``(|v| + R |w|)`` per second, a mover ``|movers_b - movers_a| / h``."""
        from .exact_cover import _arc_point

        x0, y0, th0 = float(a_pose[0]), float(a_pose[1]), float(a_pose[2])
        speed = abs(v) + self.r_circ * abs(w)
        k = len(radii)
        r = 1e-9  # the clearance is 0 where the polygon touches (exact): a contact is below 1e-9 m
        if not k and 0.5 * (c_a + c_b - speed * h) >= r:
            return None, math.inf, math.inf

        def pose_at(u: float) -> np.ndarray:
            px, py = _arc_point(x0, y0, th0, v, w, u * h)
            return np.array([px, py, th0 + w * u * h])

        def md(u: float, q: np.ndarray) -> np.ndarray:
            return self.movers(q, movers_a + u * (movers_b - movers_a), radii) if k else np.zeros(0)

        m0 = md(0.0, pose_at(0.0))
        m1 = md(1.0, pose_at(1.0))
        mvs = np.hypot(*(movers_b - movers_a).T) / h if k else np.zeros(0)
        stack = [(0.0, 1.0, c_a, c_b, m0, m1)]
        while stack:
            u0, u1, s0, s1, ma, mb = stack.pop()
            dur = (u1 - u0) * h
            ok_s = 0.5 * (s0 + s1 - speed * dur) >= r
            ok_m = (not k) or bool((0.5 * (ma + mb - (speed + mvs) * dur) >= r).all())
            if ok_s and ok_m:
                continue
            if (speed + (float(mvs.max()) if k else 0.0)) * dur <= tol_m:
                continue
            um = 0.5 * (u0 + u1)
            q = pose_at(um)
            sm = float(self.static(q[None, :])[0])
            mm = md(um, q)
            if sm < r or (k and float(mm.min()) < r):
                return um, sm, (float(mm.min()) if k else math.inf)
            stack.append((um, u1, sm, s1, mm, mb))
            stack.append((u0, um, s0, sm, ma, mm))
        return None, math.inf, math.inf


@njit(cache=True)
def _poses_pulled_below(vb, r_circ, poses, fa_old, fa_new, margin):
    for k in range(poses.shape[0]):
        x, y, th = poses[k, 0], poses[k, 1], poses[k, 2]
        c_new = poly_static_clearance(vb, r_circ, x, y, th, fa_new, margin)
        if c_new < margin and c_new < poly_static_clearance(vb, r_circ, x, y, th, fa_old, margin) - 1e-12:
            return True
    return False


def blocked_by_new(path, s_from: float, old, new, robot: RobotParams, margin_m: float, cells: np.ndarray) -> bool:
    """The polygon's version of the simulator's test whether newly sensed ``cells`` block the path:
    True when they pull the exact clearance of the footprint at a remaining path pose (heading along
    the path) below ``margin_m`` [m]. Only poses within the circumscribed radius + ``margin_m`` of
    a new cell's square can be (elsewhere the clearance is the old one). ``old``/``new`` are the
    :class:`~core.clearance.ClearanceField` before and after."""
    fp = robot.footprint
    assert fp is not None
    res = new.grid.resolution
    step = 0.5 * res
    s = np.arange(max(0.0, s_from), path.length_m + step, step)
    if len(s) < 2:
        return False
    pts = path.points_at_exact(s) if len(s) < 5000 else path.points_m
    d = np.gradient(pts, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    c = new.grid.cell_to_grid_m(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
    reach = fp.circumscribed_radius_m + float(margin_m)
    half = 0.5 * res
    lo, hi = c.min(axis=0) - half - reach, c.max(axis=0) + half + reach
    keep = ((pts >= lo) & (pts <= hi)).all(axis=1)
    pts, yaw = pts[keep], yaw[keep]
    if len(pts):
        dd = np.maximum(np.abs(pts[:, None, :] - c[None, :, :]) - half, 0.0)
        near = np.hypot(dd[..., 0], dd[..., 1]).min(axis=1) < reach + 1e-9
        pts, yaw = pts[near], yaw[near]
    if not len(pts):
        return False
    box_lo, box_hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    old.ensure_box(box_lo, box_hi)
    new.ensure_box(box_lo, box_hi)
    poses = np.ascontiguousarray(np.c_[pts, yaw], np.float64)
    return bool(_poses_pulled_below(np.ascontiguousarray(fp.vertices_m), fp.circumscribed_radius_m, poses,
                                    old.kernel_args(), new.kernel_args(), float(margin_m)))
