"""A safety filter on the DWA's command: the robot never moves into a sensed obstacle's margin,
under worst-case bounds of its own delay, slip and pose error, and stops when nothing is safe.

The paper meets internal uncertainty with an uncertainty-aware planner, UA-MPC-CBF ([26] in the
paper, Sec 4.6.1: MPC with control barrier functions over a probabilistic boundary of the noise).
This filter takes the idea to the DWA: a check in the spirit of a control barrier function (Ames,
Coogan, Egerstedt, Notomista, Sreenath, Tabuada, "Control Barrier Functions: Theory and
Applications", ECC 2019), with the barrier ``h = clearance - (radius + margin + tube)`` kept
non-negative along a *backup* manoeuvre. A candidate ``(v, omega)`` of the dynamic window is
admissible only if

    the robot drives the commands still on their way to the wheels (the known delay), then the
    candidate for one control period, then brakes at its limit along the same curvature until it
    stands, and every point of that manoeuvre, grown by a tube that bounds how far slip and pose
    error can move the true robot from the predicted one, keeps ``radius + margin`` from every
    static obstacle square of the known map, and ``radius + margin`` from every sensed mover
    grown by the mover's worst-case motion (``mover_speed_mps`` in any direction, from where it
    was seen) until the robot stands.

If the check passed at the last step, the braking command of this step is the last step's backup,
so some command stays admissible as long as nothing new is sensed (the invariance a CBF gives);
when none is, the DWA brakes at its limit. Against movers the guarantee is *passive* safety: the
robot may still be struck, but only while standing or braking at its limit
(:data:`core.control.simulate.CONTACT_CLASSES`, "struck").

**The freezing robot.** Passive safety against a mover that may go anywhere at ``mover_speed_mps``
admits no moving command while a mover stands near, and a mover that waits for the robot then
freezes both (Trautman and Krause, "Unfreezing the robot", IROS 2010). With ``evade_movers``, a
robot at rest whose moving commands were refused may take an *evasive* one (:func:`evasive_slack`):
its manoeuvre keeps the barrier from each mover's current disc and never brings the robot's centre
nearer a mover's centre, so a mover that strikes it meanwhile ran into a robot moving away or square
to it ("struck"; the passive-friendly safety of Macek, Vasquez, Fraichard and Siegwart, 2009, and
Bouraine, Fraichard and Salhi, Autonomous Robots 2012).

**The tube** (an upper bound on the distance between the true and the predicted centre, for a
unicycle whose executed speeds are ``v (1 + e_v)``, ``omega (1 + e_w)``): ``|p' - p| <= E +
int |dv| + int v |dtheta|`` with ``|dtheta| <= yaw_error + int |domega|``. The per-run bias parts
(``v_slip``, ``omega_slip``) are worst-case (linear in distance); the per-period noise parts
(``*_slip_sigma``) add ``sigmas`` standard deviations of their sum (``sqrt`` of the summed squares:
a per-period Gaussian has no worst case, so this is the probabilistic boundary of [26]). ``E`` is
``pose_error_m`` (from the known map; sensed movers are seen through the same pose, so the pose
error does not separate the robot from them) plus the prediction error over the delayed commands.
The manoeuvre is one circular arc (braking keeps the curvature), walked by sphere tracing: a
point whose clearance exceeds the bar by ``e`` proves the next ``e / (1 + G)`` of arc (clearance
is 1-Lipschitz, ``G`` bounds the tube's growth; ``1 + mover_speed / v`` per metre for a mover), so
the continuous manoeuvre is covered, not only its samples (tests/test_motion_safety.py checks it
against exact geometry), in a few checks where the clearance is large.

**Blind range.** A small obstacle seen only within ``blind_range_m`` (Sec 4.6.2's obstacles under
10 cm) is safe to meet only if the robot can stop within that range: with ``blind_range_m`` > 0 the
manoeuvre's whole travel must fit in it.

The check runs in one numba kernel over the candidates in cost order and stops at the first safe
one (:func:`pick_safe`), so a DWA step stays under 1 ms (benchmarks/bench_dwa.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..clearance.field import static_clearance_pair
from ..params import param, validate_params

__all__ = ["SafetyFilterParams", "FilterContext", "pick_safe", "pick_evasive", "evasive_slack", "evade", "unstick", "filter_pick", "command_slack", "pending_context", "bounds_for",
           "backup_plan", "tube_radii"]


@dataclass(frozen=True)
class SafetyFilterParams:
    """Worst-case bounds the safety filter assumes (ours; all zero but the mover speed and margins:
    an undisturbed robot). :func:`bounds_for` derives them from a robot's disturbances."""

    margin_m: float = param(
        0.005, unit="m", lo=0.0, hi=10.0,
        doc="""Clearance [m] beyond the robot radius the worst-case disc keeps from static obstacle squares
        (half the DWA's ``hard_margin_m``, so the DWA never leaves the robot inside it without noise).""",
        why="""metres beyond any robot's margin""")
    mover_margin_m: float = param(
        0.02, unit="m", lo=0.0, hi=10.0,
        doc="""Clearance [m] beyond both radii the worst-case disc keeps from a mover's worst-case disc.""",
        why="""metres beyond any robot's margin""")
    mover_speed_mps: float = param(
        1.5, unit="m/s", lo=0.0, hi=100.0, source="Sec 4.6.2",
        doc="""Worst-case speed [m/s] of a sensed mover, in any direction, from where it was seen: the fastest
        pedestrian of Sec 4.6.2 (0.5-1.5 m/s). 0 trusts the mover to stand still.""",
        why="""faster than any mover""")
    mover_error_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Bound [m] on the error of a sensed mover's position.""",
        why="""beyond any map""")
    pose_error_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Bound [m] on the distance between the true and the estimated position (against the known map).""",
        why="""beyond any map""")
    yaw_error_rad: float = param(
        0.0, unit="rad", lo=0.0, hi=math.pi,
        doc="""Bound [rad] on the heading error of the estimated pose.""",
        why="""half a turn: no heading at all""")
    v_slip: float = param(
        0.0, lo=0.0, hi=0.9,
        doc="""Bound on the per-run bias of the executed linear speed [fraction of the command].""")
    omega_slip: float = param(
        0.0, lo=0.0, hi=0.9,
        doc="""Bound on the per-run bias of the executed angular speed [fraction].""")
    v_slip_sigma: float = param(
        0.0, lo=0.0, hi=10.0,
        doc="""Standard deviation of the per-period noise on the executed linear speed [fraction].""",
        why="""ten times the commanded speed""")
    omega_slip_sigma: float = param(
        0.0, lo=0.0, hi=10.0,
        doc="""Standard deviation of the per-period noise on the executed angular speed [fraction].""",
        why="""as v_slip_sigma""")
    sigmas: float = param(
        3.0, lo=0.0, hi=100.0,
        doc="""How many standard deviations of the summed per-period noise the tube holds (3: 99.7 %).""",
        why="""far beyond any tail a tube needs""")
    range_error_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Bound [m] on where a sensed obstacle square may lie off its true place (range noise, cell
        rounding); added to the static margin.""",
        why="""beyond any map""")
    blind_range_m: float = param(
        0.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Range [m] (robot centre to an obstacle's edge) within which the smallest obstacles are seen;
        the manoeuvre's travel must fit in it less radius and margin. 0: no such limit.""",
        why="""beyond any robot sensor""")
    rest_margin_m: float = param(
        0.005, unit="m", lo=0.0, hi=10.0,
        doc="""Extra clearance [m] the manoeuvre keeps where it ends (the robot stands there): a robot parked
        right on the barrier could prove no move away from it.""",
        why="""metres beyond any robot's margin""")
    max_checks: int = param(
        200, lo=2, hi=100000,
        doc="""Most checks along one manoeuvre (sphere tracing takes long steps where the clearance is large
        and short ones near the margin); a manoeuvre that grazes the margin for longer is refused.""")
    evade_movers: bool = param(
        True,
        doc="""When the passive check refuses every cheaper moving command because of movers, admit a moving
        command whose whole backup manoeuvre keeps ``radius + mover_margin`` (and the tube) from every sensed
        mover's *current* disc, never closes in on any mover's centre, and passes the static check: the
        robot moves away or sideways out of a mover's way instead of freezing in it (the freezing-robot
        problem of passive safety). False: passive safety only.""")
    face_away: bool = param(
        False,
        doc="""With ``evade_movers``: a robot at rest with no evasive command turns on the spot to face away from
        the nearest mover (:func:`evade`). Off by default: it unfreezes sooner but made the robot weave among
        the robustness sweep's wandering pedestrians (docs/robustness.md).""")

    unstick_static: bool = param(
        False,
        doc="""When the robot at rest wants to move and the pick stands still: first any admissible moving command
        the cost-ordered check never reached (the pick stopped at the standing one) that passes the full check;
        with none, and every moving command refused by the *static* barrier alone, a turn on the spot toward the
        heading nearest the target from which the slowest straight command passes the static check
        (:func:`unstick`). A robot that sensing or a grown pose bound left inside the static barrier can then
        turn away from the wall and drive out, instead of standing until the run gives up: the barrier's tube
        grows along any translation, so only a heading that gains clearance faster restores it. Off by default:
        it gives up no safety the filter's bounds promise, but under the combined disturbances the EKF's pose
        bound does not hold (docs/robustness.md), and robots it freed hit walls the bound said they cleared.""")

    def __post_init__(self) -> None:
        validate_params(self)


@dataclass(frozen=True)
class FilterContext:
    """What the filter needs beyond the decision pose, when that pose is a prediction
    (:func:`pending_context`): the delayed commands' time, travel and error."""

    t0_s: float = 0.0
    """Time [s] from now until the decided command reaches the wheels (the commands in the pipeline)."""
    tube_m: float = 0.0
    """Bound [m] on the predicted pose's position error from the commands in the pipeline (slip)."""
    yaw_rad: float = 0.0
    """Bound [rad] on its heading error from them."""
    travel_m: float = 0.0
    """Distance [m] the commands in the pipeline drive (counts against the blind range)."""
    movers: np.ndarray | None = None
    """``(K, 5)`` movers as sensed now (None: the movers the DWA was given)."""
    pose_error_m: float | None = None
    """Pose error bound [m] for this step (e.g. from a state estimator's covariance); None: the params'."""
    yaw_error_rad: float | None = None
    """Heading error bound [rad] for this step (from a state estimator); None: the params'."""


_NO_CONTEXT = FilterContext()
"""The context of a decision from the measured pose (frozen: shared)."""


# ------------------------------------------------------------------------------ the kernel
@njit(cache=True, inline="always")
def _mover_gap(x, y, tau, movers, s_mover, t0):
    """Smallest distance [m] from (x, y) to where a mover may be at manoeuvre time ``tau``."""
    best = math.inf
    for m in range(movers.shape[0]):
        g = (math.sqrt((x - movers[m, 0]) ** 2 + (y - movers[m, 1]) ** 2) - movers[m, 4]
             - s_mover * (t0 + tau))
        if g < best:
            best = g
    return best


@njit(cache=True, inline="always")
def _excess_at(sig, L, n_used, sp, sv, s2v, s2w, dt, kappa, x0, y0, c0, s0, fa, movers, t0, e_pred, yaw_pred,
               pose_e, yaw_pose, bv, bw, k_sv, k_sw, bar_s, bar_m, s_mover, sign_only):
    """The excesses [m] (clearance less bar and tube) at arc length ``sig``: (static, movers).
    ``sign_only``: a negative mover excess is returned with the static one as ``inf`` (not looked
    up: the caller's minimum is negative either way)."""
    x, y, tau, tube_m, tube_s = _point_at(sig, n_used, sp, sv, s2v, s2w, dt, kappa, x0, y0, c0, s0, e_pred, yaw_pred,
                                          pose_e, yaw_pose, bv, bw, k_sv, k_sw)
    em = math.inf
    if movers.shape[0] > 0:
        em = _mover_gap(x, y, tau, movers, s_mover, t0) - (bar_m + tube_m)
        if sign_only and em < 0.0:
            return math.inf, em
    c, c_lo = static_clearance_pair(x, y, fa, bar_s + tube_s + 0.5)
    es = c_lo - (bar_s + tube_s)
    return es, em


@njit(cache=True, inline="always")
def _point_at(sig, n_used, sp, sv, s2v, s2w, dt, kappa, x0, y0, c0, s0, e_pred, yaw_pred, pose_e, yaw_pose, bv, bw,
              k_sv, k_sw):
    """``(x, y, tau, tube_m, tube_s)`` at arc length ``sig`` of the manoeuvre: the centre [m], the
    manoeuvre time [s] and the tube [m] against movers and against the static map."""
    j = 0
    while j < n_used - 1 and sig >= sp[j + 1]:
        j += 1
    u = sig - sp[j]
    tau = j * dt + u / sv[j]
    phi = kappa * sig
    if abs(phi) < 1e-4:
        f = 1.0 - phi * phi / 6.0
        gg = phi / 2.0 - phi * phi * phi / 24.0
    else:
        f = math.sin(phi) / phi
        gg = (1.0 - math.cos(phi)) / phi
    x = x0 + sig * (c0 * f - s0 * gg)
    y = y0 + sig * (s0 * f + c0 * gg)
    along = bv * sig + k_sv * math.sqrt(s2v[j] + u * u)
    nw = k_sw * math.sqrt(s2w[j] + (kappa * u) ** 2)
    tube_m = e_pred + along + sig * (yaw_pred + nw) + 0.5 * bw * abs(kappa) * sig * sig
    tube_s = tube_m + pose_e + sig * yaw_pose
    return x, y, tau, tube_m, tube_s


@njit(cache=True)
def braking_pieces(v, kappa, a_brake, dt):
    """The worst-case braking manoeuvre from speed ``v`` [m/s] at curvature ``kappa`` [1/m] as its
    control periods: period ``j`` runs at ``sv[j]`` from arc length ``sp[j]``; ``s2v[j]`` and
    ``s2w[j]`` sum ``(v_i dt)^2`` and ``(kappa v_i dt)^2`` over the earlier periods (the slip
    tube's growth). Returns ``(sp, sv, s2v, s2w, L, acc_v, acc_w, n_used)``: ``L`` the length [m],
    ``acc_*`` the sums over all periods, ``n_used`` how many periods move."""
    n_p = braking_periods(v, a_brake, dt)
    sp = np.zeros(n_p)
    sv = np.zeros(n_p)
    s2v = np.zeros(n_p)
    s2w = np.zeros(n_p)
    L, acc_v, acc_w, n_used = braking_pieces_into(v, kappa, a_brake, dt, sp, sv, s2v, s2w)
    return sp, sv, s2v, s2w, L, acc_v, acc_w, n_used


@njit(cache=True, inline="always")
def braking_periods(v, a_brake, dt):
    """How many control periods :func:`braking_pieces` sizes its arrays for (from speed ``v``)."""
    return 1 + int(math.ceil(v / (a_brake * dt) + 1e-9))


@njit(cache=True, inline="always")
def braking_pieces_into(v, kappa, a_brake, dt, sp, sv, s2v, s2w):
    """:func:`braking_pieces` into given arrays of at least :func:`braking_periods` entries (only
    the first ``n_used`` are written, and read by the callers); returns ``(L, acc_v, acc_w, n_used)``."""
    n_p = braking_periods(v, a_brake, dt)
    L = 0.0
    acc_v = 0.0
    acc_w = 0.0
    n_used = 0
    for j in range(n_p):
        vj = v - j * a_brake * dt if j > 0 else v
        if vj <= 1e-12:
            break
        sp[j] = L
        sv[j] = vj
        s2v[j] = acc_v
        s2w[j] = acc_w
        L += vj * dt
        acc_v += (vj * dt) ** 2
        acc_w += (kappa * vj * dt) ** 2
        n_used = j + 1
    return L, acc_v, acc_w, n_used


@njit(cache=True)
def command_slack(x0, y0, th0, v, om, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose,
                  bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e, max_checks,
                  blind, travel0, rest):
    """Smallest slack [m] of the backup manoeuvre of command ``(v, om)`` from ``(x0, y0, th0)``:
    the candidate for ``dt``, then braking at ``a_brake`` per period along the same curvature (one
    circular arc). >= 0 means safe (see the module doc); a negative value is the first violation
    found. ``k_sv``, ``k_sw`` are sigmas x the noise deviations.

    The arc is walked by sphere tracing: at a point with static excess ``e`` (clearance less the
    bar and the tube) every point within ``e / (1 + G)`` of arc keeps the bar, ``G`` bounding the
    tube's growth per metre; for movers the step also covers their worst-case approach (``1 +
    s_mover / v`` per metre at speed ``v``). A walk that needs more than ``max_checks`` steps
    (grazing the margin) is refused. Where the manoeuvre ends (the robot stands) it must keep
    ``rest`` more: a robot parked right on the barrier could prove no move away from it."""
    n_p = braking_periods(v, a_brake, dt) if v > 1e-12 else 1
    buf = np.zeros((4, n_p))
    return _slack(x0, y0, th0, v, om, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose, bv, bw, k_sv,
                  k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e, max_checks, blind, travel0, rest,
                  buf[0], buf[1], buf[2], buf[3], math.nan, False)[0]


@njit(cache=True)
def _slack(x0, y0, th0, v, om, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose, bv, bw, k_sv, k_sw,
           radius, margin_s, range_e, margin_m, s_mover, mover_e, max_checks, blind, travel0, rest,
           sp, sv, s2v, s2w, es0, sign_only):
    """:func:`command_slack` as ``(slack, es0)``, the braking pieces written into ``sp``, ``sv``,
    ``s2v``, ``s2w`` (:func:`braking_pieces_into`). ``es0`` is the static excess where the manoeuvre
    starts, the same for every command from this pose (NaN: not known yet; the one found is
    returned for the next command). ``sign_only``: only the slack's sign is wanted (:func:`_pick`),
    so a negative mover excess ends the check before the static look-up at the same point (the
    value returned is then that excess, not the smallest)."""
    k_m = movers.shape[0]
    bar_s = radius + margin_s + range_e
    bar_m = radius + margin_m + mover_e
    if v <= 1e-12:
        if travel0 <= 1e-12:
            return math.inf, es0  # a robot that does not translate drives into nothing
        # the pipeline still moves the robot, the candidate does not: only where it ends up is left
        c, c_lo = static_clearance_pair(x0, y0, fa, bar_s + pose_e + e_pred + 1.0)
        worst = c_lo - (bar_s + pose_e + e_pred + rest)
        if k_m > 0:
            g = _mover_gap(x0, y0, 0.0, movers, s_mover, t0) - bar_m - e_pred
            if g < worst:
                worst = g
        return worst, es0
    kappa = om / v
    # the pieces: period j at speed v_j from arc length S_j
    L, acc_v, acc_w, n_used = braking_pieces_into(v, kappa, a_brake, dt, sp, sv, s2v, s2w)
    ak = abs(kappa)
    nw_end = k_sw * math.sqrt(acc_w)
    g_lat_m = yaw_pred + nw_end + L * ak * (k_sw + bw)
    g_m = bv + k_sv + g_lat_m
    g_s = g_m + yaw_pose
    c0 = math.cos(th0)
    s0 = math.sin(th0)
    worst = math.inf
    # the static barrier a manoeuvre keeps: 0 along it and ``rest`` where it ends; a robot already
    # inside (new obstacles sensed, the pose bound grown) may move only to end up better off than
    # now, dipping at most ``eps`` on the way (h >= 0 is restored, never given up further)
    if es0 != es0:  # at sig = 0 the tube is e_pred + pose_e whatever the command
        es0, _em0 = _excess_at(0.0, L, n_used, sp, sv, s2v, s2w, dt, kappa, x0, y0, c0, s0, fa, movers, t0, e_pred,
                               yaw_pred, pose_e, yaw_pose, bv, bw, k_sv, k_sw, bar_s, bar_m, s_mover, False)
    eps = 0.002
    f_int = 0.0
    f_end = rest
    if es0 - eps < 0.0:
        f_int = es0 - eps
    if es0 + eps < rest:
        f_end = es0 + eps
    # cheap refusals first: a manoeuvre that fails usually fails where the tube and the movers'
    # discs are largest, at its end, or half-way
    for probe in (L, 0.5 * L):
        es, em = _excess_at(probe, L, n_used, sp, sv, s2v, s2w, dt, kappa, x0, y0, c0, s0, fa, movers, t0, e_pred,
                            yaw_pred, pose_e, yaw_pose, bv, bw, k_sv, k_sw, bar_s, bar_m, s_mover, sign_only)
        e = min(es - (f_end if probe == L else f_int), em)
        if e < 0.0:
            return e, es0
    sig = 0.0
    j = 0
    checks = 0
    while True:
        # where and when
        while j < n_used - 1 and sig >= sp[j + 1]:
            j += 1
        u = sig - sp[j]
        tau = j * dt + u / sv[j]
        phi = kappa * sig
        if abs(phi) < 1e-4:
            f = 1.0 - phi * phi / 6.0
            gg = phi / 2.0 - phi * phi * phi / 24.0
        else:
            f = math.sin(phi) / phi
            gg = (1.0 - math.cos(phi)) / phi
        x = x0 + sig * (c0 * f - s0 * gg)
        y = y0 + sig * (s0 * f + c0 * gg)
        # the tube at sig
        along = bv * sig + k_sv * math.sqrt(s2v[j] + u * u)
        nw = k_sw * math.sqrt(s2w[j] + (kappa * u) ** 2)
        lat_m = sig * (yaw_pred + nw) + 0.5 * bw * ak * sig * sig
        tube_m = e_pred + along + lat_m
        tube_s = tube_m + pose_e + sig * yaw_pose
        em = math.inf
        if k_m > 0:
            em = _mover_gap(x, y, tau, movers, s_mover, t0) - (bar_m + tube_m)
            if sign_only and em < 0.0:
                return em, es0
        c, c_lo = static_clearance_pair(x, y, fa, bar_s + tube_s + 0.5)
        e = c_lo - (bar_s + tube_s) - (f_end if sig >= L else f_int)
        step = e / (1.0 + g_s)
        if k_m > 0:
            if em < e:
                e = em
            st = em / (1.0 + s_mover / sv[j] + g_m)
            if st < step:
                step = st
        if e < worst:
            worst = e
        if e < 0.0:
            return e, es0
        if sig >= L:
            break
        checks += 1
        if checks >= max_checks:
            return -1e-3, es0  # grazing the margin for too long to prove: refused
        nxt = sig + step
        if j < n_used - 1 and nxt > sp[j + 1]:
            nxt = sp[j + 1]  # re-evaluate at the piece boundary (the speed drops there)
        if nxt > L:
            nxt = L
        if nxt <= sig:
            return -1e-3, es0
        sig = nxt
    if blind > 0.0:
        tube_end = (e_pred + bv * L + k_sv * math.sqrt(acc_v) + L * (yaw_pred + nw_end + yaw_pose)
                    + 0.5 * bw * ak * L * L + pose_e)
        sl_b = blind - radius - margin_s - v * dt - (travel0 + L + tube_end)
        if sl_b < worst:
            worst = sl_b
    return worst, es0


@njit(cache=True)
def _pick(order, vs, ws, flags, x0, y0, th0, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose,
          bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e, max_checks, blind, travel0,
          rest):
    # one set of braking-piece arrays for every command (sized for the fastest), the start's
    # static excess looked up once (:func:`_slack`), and only each slack's sign computed
    v_top = 0.0
    for q in range(order.shape[0]):
        v_top = max(v_top, vs[order[q]])
    buf = np.zeros((4, braking_periods(v_top, a_brake, dt) if v_top > 1e-12 else 1))
    es0 = math.nan
    c0 = math.cos(th0)
    s0 = math.sin(th0)
    bar_m = radius + margin_m + mover_e
    for q in range(order.shape[0]):
        i = order[q]
        v = vs[i]
        if movers.shape[0] > 0 and v > 1e-12:
            # _slack's first refusal test, its mover part, here: where the manoeuvre ends a mover may be
            kappa = ws[i] / v
            L, _acc_v, _acc_w, n_used = braking_pieces_into(v, kappa, a_brake, dt, buf[0], buf[1], buf[2], buf[3])
            x, y, tau, tube_m, _tube_s = _point_at(L, n_used, buf[0], buf[1], buf[2], buf[3], dt, kappa, x0, y0, c0,
                                                   s0, e_pred, yaw_pred, pose_e, yaw_pose, bv, bw, k_sv, k_sw)
            if _mover_gap(x, y, tau, movers, s_mover, t0) - (bar_m + tube_m) < 0.0:
                flags[i] = 0
                continue
        sl, es0 = _slack(x0, y0, th0, vs[i], ws[i], dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e,
                         yaw_pose, bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e,
                         max_checks, blind, travel0, rest, buf[0], buf[1], buf[2], buf[3], es0, True)
        if sl >= 0.0:
            flags[i] = 1
            return i
        flags[i] = 0
    return -1


@njit(cache=True)
def _closes_in(x0, y0, th0, v, om, dt, a_brake, movers):
    """Does the backup manoeuvre of ``(v, om)`` (one circular arc) ever bring the robot's centre
    nearer a mover's current centre? The squared distance to a point along a circle is a sinusoid
    of the turned angle, so over less than half a turn it does not dip between two ends where it
    does not decrease: the ends decide (a longer turn is refused)."""
    L = v * dt
    j = 1
    while True:
        vj = v - j * a_brake * dt
        if vj <= 1e-12:
            break
        L += vj * dt
        j += 1
    kappa = om / v
    phi = kappa * L
    if abs(phi) >= math.pi:
        return True
    if abs(phi) < 1e-4:
        f = 1.0 - phi * phi / 6.0
        gg = phi / 2.0 - phi * phi * phi / 24.0
    else:
        f = math.sin(phi) / phi
        gg = (1.0 - math.cos(phi)) / phi
    c0 = math.cos(th0)
    s0 = math.sin(th0)
    x1 = x0 + L * (c0 * f - s0 * gg)
    y1 = y0 + L * (s0 * f + c0 * gg)
    c1 = math.cos(th0 + phi)
    s1 = math.sin(th0 + phi)
    for m in range(movers.shape[0]):
        if c0 * (x0 - movers[m, 0]) + s0 * (y0 - movers[m, 1]) < 0.0:
            return True
        if c1 * (x1 - movers[m, 0]) + s1 * (y1 - movers[m, 1]) < 0.0:
            return True
    return False


@njit(cache=True)
def evasive_slack(x0, y0, th0, v, om, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose,
                  bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e, max_checks,
                  blind, travel0, rest):
    """Slack [m] of ``(v, om)`` as an evasive command (``SafetyFilterParams.evade_movers``): the
    :func:`command_slack` of its backup manoeuvre against the movers' *current* discs (no growth)
    and the static map, and -1 if the manoeuvre closes in on any mover's centre or does not move.
    ``s_mover`` is ignored (the same arguments as :func:`command_slack`)."""
    if v <= 1e-12 or movers.shape[0] == 0:
        return -1.0
    if _closes_in(x0, y0, th0, v, om, dt, a_brake, movers):
        return -1.0
    return command_slack(x0, y0, th0, v, om, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose,
                         bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, 0.0, mover_e, max_checks,
                         blind, travel0, rest)


@njit(cache=True)
def _pick_evasive(order, vs, ws, x0, y0, th0, dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e, yaw_pose,
                  bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e, max_checks, blind,
                  travel0, rest):
    for q in range(order.shape[0]):
        i = order[q]
        sl = evasive_slack(x0, y0, th0, vs[i], ws[i], dt, a_brake, fa, movers, t0, e_pred, yaw_pred, pose_e,
                           yaw_pose, bv, bw, k_sv, k_sw, radius, margin_s, range_e, margin_m, s_mover, mover_e,
                           max_checks, blind, travel0, rest)
        if sl >= 0.0:
            return i
    return -1


def _args(params: SafetyFilterParams, ctx: FilterContext, robot) -> tuple:
    pose_e = params.pose_error_m if ctx.pose_error_m is None else float(ctx.pose_error_m)
    yaw_e = params.yaw_error_rad if ctx.yaw_error_rad is None else float(ctx.yaw_error_rad)
    return (float(ctx.t0_s), float(ctx.tube_m), float(ctx.yaw_rad), pose_e, yaw_e,
            params.v_slip, params.omega_slip, params.sigmas * params.v_slip_sigma,
            params.sigmas * params.omega_slip_sigma, robot.radius_m, params.margin_m, params.range_error_m,
            params.mover_margin_m, params.mover_speed_mps, params.mover_error_m, params.max_checks,
            params.blind_range_m, float(ctx.travel_m), params.rest_margin_m)


def pick_safe(order: np.ndarray, vs: np.ndarray, ws: np.ndarray, *, x0: float, y0: float, th0: float, dt: float,
              robot, fa: tuple, movers: np.ndarray, params: SafetyFilterParams,
              ctx: FilterContext | None = None) -> tuple[int, np.ndarray]:
    """The first command of ``order`` (indices into ``vs``/``ws``) whose backup manoeuvre is safe,
    or -1; and ``(S,)`` int8 flags: 1 safe, 0 not, -1 not checked (2: :func:`filter_pick`'s evasive pick). The static field's tiles around
    the robot must be built (the DWA's rollouts reach further than the manoeuvre)."""
    ctx = ctx if ctx is not None else _NO_CONTEXT
    flags = np.full(len(vs), -1, np.int8)
    mv = movers if ctx.movers is None else ctx.movers
    mv = np.ascontiguousarray(np.asarray(mv, dtype=np.float64).reshape(-1, 5))
    i = _pick(np.ascontiguousarray(order, dtype=np.int64), vs, ws, flags, x0, y0, th0, dt, robot.accel_mps2, fa, mv,
              *_args(params, ctx, robot))
    return int(i), flags


def pick_evasive(order: np.ndarray, vs: np.ndarray, ws: np.ndarray, *, x0: float, y0: float, th0: float,
                 dt: float, robot, fa: tuple, movers: np.ndarray, params: SafetyFilterParams,
                 ctx: FilterContext | None = None) -> int:
    """The first command of ``order`` that passes as an evasive command (:func:`evasive_slack`), or
    -1. Called when the passive check (:func:`pick_safe`) refused a cheaper moving command."""
    ctx = ctx if ctx is not None else FilterContext()
    mv = movers if ctx.movers is None else ctx.movers
    mv = np.ascontiguousarray(np.asarray(mv, dtype=np.float64).reshape(-1, 5))
    if not len(mv) or not len(order):
        return -1
    return int(_pick_evasive(np.ascontiguousarray(order, dtype=np.int64), vs, ws, x0, y0, th0, dt, robot.accel_mps2,
                             fa, mv, *_args(params, ctx, robot)))


def evade(best: int, order: np.ndarray, flags: np.ndarray, adm: np.ndarray, vs: np.ndarray, ws: np.ndarray, *,
          x0: float, y0: float, th0: float, v0: float, target: np.ndarray, dt: float, robot, fa: tuple,
          movers: np.ndarray, params: SafetyFilterParams, ctx: FilterContext | None = None) -> tuple[int, bool]:
    """The freezing robot (``evade_movers``): the DWA's pick ``best`` (-1: none) stands still while
    movers are near and a moving command was refused (by :func:`pick_safe`'s ``flags`` before
    ``best`` in ``order``, or none was admissible, ``adm``, by the DWA's own mover prediction). Then
    the first evasive command (:func:`pick_evasive`): the DWA's admissible commands in cost order, then
    the rest nearest the ``target``'s heading; with none, ``face_away`` and the robot at rest (``v0``), a turn on the
    spot toward the heading nearest the target that faces away from the nearest mover
    (``AWAY_RAD`` inside that half-plane), checked like any command. ``(index, evasive?)``."""
    mv = movers if ctx is None or ctx.movers is None else ctx.movers
    mv = np.asarray(mv, dtype=np.float64).reshape(-1, 5)
    moving = vs > 1e-9
    if not len(mv):
        return best, False
    upto = order if best < 0 else order[: int(np.flatnonzero(order == best)[0])]
    if not (np.any((flags[upto] == 0) & moving[upto]) or not np.any(moving[order])):
        return best, False
    a_tgt = math.atan2(float(target[1]) - y0, float(target[0]) - x0)
    rest = np.flatnonzero(moving & ~adm)
    miss = np.abs(np.remainder(th0 + ws[rest] * dt - a_tgt + math.pi, 2.0 * math.pi) - math.pi)
    rest = rest[np.lexsort((-vs[rest], miss))]
    pool = np.concatenate([order[moving[order]], rest])
    i = pick_evasive(pool, vs, ws, x0=x0, y0=y0, th0=th0, dt=dt, robot=robot, fa=fa, movers=movers, params=params,
                     ctx=ctx)
    if i >= 0:
        return i, True
    still = np.flatnonzero(~moving)
    if v0 > 1e-9 or not len(still) or not params.face_away:
        return best, False
    k = int(np.argmin(np.hypot(mv[:, 0] - x0, mv[:, 1] - y0) - mv[:, 4]))
    a_away = math.atan2(y0 - mv[k, 1], x0 - mv[k, 0])
    off = math.remainder(a_tgt - a_away, 2.0 * math.pi)
    lim = 0.5 * math.pi - AWAY_RAD
    want = a_tgt if abs(off) <= lim else a_away + math.copysign(lim, off)
    miss = np.abs(np.remainder(th0 + ws[still] * dt - want + math.pi, 2.0 * math.pi) - math.pi)
    i, _f = pick_safe(still[np.argsort(miss, kind="stable")], vs, ws, x0=x0, y0=y0, th0=th0, dt=dt, robot=robot,
                      fa=fa, movers=movers, params=params, ctx=ctx)
    return (i, True) if i >= 0 and i != best else (best, False)


AWAY_RAD = 0.2
"""How far [rad] inside the half-plane facing away from a mover a frozen robot turns (:func:`evade`)."""


UNSTICK_HEADINGS = 36
"""Headings (evenly spaced, the current one first) :func:`unstick` probes for a way out of the static barrier."""


def unstick(best: int, order: np.ndarray, flags: np.ndarray, vs: np.ndarray, ws: np.ndarray, *, x0: float, y0: float,
            th0: float, v0: float, target: np.ndarray, dt: float, robot, fa: tuple, movers: np.ndarray,
            params: SafetyFilterParams, ctx: FilterContext | None = None) -> tuple[int, bool]:
    """A robot that wants to move but whose pick ``best`` stands still (``unstick_static``):

    1. the admissible moving commands of ``order`` after ``best`` (the cost-ordered check stopped at
       ``best`` and never reached them), the first that passes the full check (:func:`pick_safe`);
    2. with none, the robot at rest (``v0``) and nothing pending moving it, and the slowest straight
       command from the current heading refused by the static barrier alone (no mover in the check):
       the headings from which that command passes the static check; the one nearest the
       ``target``'s direction is turned toward on the spot (the still commands of the window that
       bring the heading nearest it, checked like any command). Turning on the spot drives into
       nothing, so this gives up no safety; it only lets a robot inside the static barrier (new
       cells sensed, a grown pose bound) face a way out.

    ``(index, changed?)``."""
    moving = vs > 1e-9
    ctx = ctx if ctx is not None else FilterContext()
    after = order[moving[order] & (flags[order] == -1)]
    if len(after):
        i, f2 = pick_safe(after, vs, ws, x0=x0, y0=y0, th0=th0, dt=dt, robot=robot, fa=fa, movers=movers, params=params,
                          ctx=ctx)
        checked = after[f2[after] >= 0]
        flags[checked] = f2[checked]
        if i >= 0:
            return i, True
    still = np.flatnonzero(~moving)
    if v0 > 1e-9 or ctx.travel_m > 1e-12 or not len(still):
        return best, False
    from dataclasses import replace

    none = np.zeros((0, 5))
    c0 = replace(ctx, movers=none)
    v_probe = float(min(robot.v_max_mps, robot.accel_mps2 * dt))
    heads = th0 + np.arange(UNSTICK_HEADINGS) * (2.0 * math.pi / UNSTICK_HEADINGS)
    ok = np.array([slack_of(v_probe, 0.0, x0=x0, y0=y0, th0=float(h), dt=dt, robot=robot, fa=fa, movers=none,
                            params=params, ctx=c0) >= 0.0 for h in heads])
    if ok[0] or not ok.any():
        return best, False  # the static barrier does not hold the robot here, or no heading gets out
    a_tgt = math.atan2(float(target[1]) - y0, float(target[0]) - x0)
    miss_h = np.abs(np.remainder(heads - a_tgt + math.pi, 2.0 * math.pi) - math.pi)
    want = float(heads[np.flatnonzero(ok)[np.argmin(miss_h[ok])]])
    err = np.abs(np.remainder(th0 + ws[still] * dt - want + math.pi, 2.0 * math.pi) - math.pi)
    now = abs(math.remainder(th0 - want, 2.0 * math.pi))
    still = still[err < now - 1e-9]
    if not len(still):
        return best, False
    i, _f = pick_safe(still[np.argsort(err[err < now - 1e-9], kind="stable")], vs, ws, x0=x0, y0=y0, th0=th0, dt=dt,
                      robot=robot, fa=fa, movers=movers, params=params, ctx=ctx)
    return (i, True) if i >= 0 and i != best else (best, False)


def filter_pick(order: np.ndarray, adm: np.ndarray, vs: np.ndarray, ws: np.ndarray, *, state, dt: float, robot,
                fa: tuple, movers: np.ndarray, params: SafetyFilterParams, ctx: FilterContext | None,
                target: np.ndarray, wants_to_move: bool) -> tuple[int, np.ndarray]:
    """The DWA's pick through the filter: :func:`pick_safe` over ``order`` (the admissible ``adm``
    commands in cost order), then, with ``evade_movers``, when the robot ``wants_to_move`` (it wants
    speed and can stop this period) but the pick stands still, :func:`evade` (its pick flagged 2),
    and with ``unstick_static``, if the pick still stands, :func:`unstick` (flagged 2 too)."""
    best, flags = pick_safe(order, vs, ws, x0=state.x_m, y0=state.y_m, th0=state.yaw_rad, dt=dt, robot=robot,
                            fa=fa, movers=movers, params=params, ctx=ctx)
    if params.evade_movers and wants_to_move and (best < 0 or vs[best] <= 1e-9):
        b, ev = evade(best, order, flags, adm, vs, ws, x0=state.x_m, y0=state.y_m, th0=state.yaw_rad,
                      v0=state.v_mps, target=target, dt=dt, robot=robot, fa=fa, movers=movers, params=params, ctx=ctx)
        if ev:
            best = b
            flags[b] = 2
    if params.unstick_static and wants_to_move and (best < 0 or vs[best] <= 1e-9):
        b, ch = unstick(best, order, flags, vs, ws, x0=state.x_m, y0=state.y_m, th0=state.yaw_rad, v0=state.v_mps,
                        target=target, dt=dt, robot=robot, fa=fa, movers=movers, params=params, ctx=ctx)
        if ch:
            best = b
            flags[b] = 2
    return best, flags


def slack_of(v: float, omega: float, *, x0: float, y0: float, th0: float, dt: float, robot, fa: tuple,
             movers: np.ndarray, params: SafetyFilterParams, ctx: FilterContext | None = None) -> float:
    """:func:`command_slack` of one command [m] (>= 0: safe)."""
    ctx = ctx if ctx is not None else FilterContext()
    mv = movers if ctx.movers is None else ctx.movers
    mv = np.ascontiguousarray(np.asarray(mv, dtype=np.float64).reshape(-1, 5))
    return float(command_slack(x0, y0, th0, float(v), float(omega), dt, robot.accel_mps2, fa, mv,
                               *_args(params, ctx, robot)))


# ------------------------------------------------------------------------------ the manoeuvre, for checks
def backup_plan(v: float, omega: float, *, dt: float, accel_mps2: float) -> list[tuple[float, float]]:
    """The backup manoeuvre as per-period commands ``[(v, omega), ...]``: the candidate, then
    braking at ``accel_mps2`` along its curvature until it stands."""
    out = [(float(v), float(omega))]
    vj, wj, j = float(v), float(omega), 0
    while vj > 1e-12:
        j += 1
        vn = max(0.0, v - j * accel_mps2 * dt)
        wj = wj * (vn / vj)
        vj = vn
        if vj > 1e-12:
            out.append((vj, wj))
    return out


def tube_radii(plan: list[tuple[float, float]], *, dt: float, params: SafetyFilterParams, times_s: np.ndarray,
               e0_m: float = 0.0, yaw0_rad: float = 0.0, with_pose: bool = True, n_sub: int = 200) -> np.ndarray:
    """The tube [m] at ``times_s`` along a per-period plan, written plainly (tighter than the
    kernel's bound, for tests and drawing): ``E + bias_v s + k sigma_v sqrt(sum (v dt)^2) +
    int v (yaw + bias_w int|w| + k sigma_w sqrt(sum (w dt)^2)) dt``, the integral on ``n_sub`` steps
    per period, each at its end value (the heading bound only grows, so this bounds it from above)."""
    k = params.sigmas
    yaw = yaw0_rad + (params.yaw_error_rad if with_pose else 0.0)
    e0 = e0_m + (params.pose_error_m if with_pose else 0.0)
    h = dt / n_sub
    tube = [e0]
    s = s2v = sw = s2w = lat = 0.0
    for vj, wj in plan:
        for q in range(1, n_sub + 1):
            u = q * h
            dth = yaw + params.omega_slip * (sw + abs(wj) * u) + k * params.omega_slip_sigma * math.sqrt(s2w + (wj * u) ** 2)
            lat += vj * h * dth
            along = params.v_slip * (s + vj * u) + k * params.v_slip_sigma * math.sqrt(s2v + (vj * u) ** 2)
            tube.append(e0 + along + lat)
        s += vj * dt
        sw += abs(wj) * dt
        s2v += (vj * dt) ** 2
        s2w += (wj * dt) ** 2
    tg = np.arange(len(tube)) * h
    tb = np.asarray(tube)
    idx = np.clip(np.searchsorted(tg, np.asarray(times_s, dtype=np.float64) - 1e-12, side="left"), 0, len(tb) - 1)
    return tb[idx]  # the value at the first grid time at or after each asked time (the tube only grows)


def pending_context(pending, *, dt: float, params: SafetyFilterParams, movers_now: np.ndarray | None = None,
                    pose_error_m: float | None = None, yaw_error_rad: float | None = None) -> FilterContext:
    """The :class:`FilterContext` of a decision taken from the pose predicted after ``pending``
    (the ``(v, omega)`` commands still on their way to the wheels, one control period each)."""
    k = params.sigmas
    s = s2v = sw = s2w = lat = 0.0
    for v, w in pending:
        v, w = float(v), float(w)
        s += abs(v) * dt
        sw += abs(w) * dt
        s2v += (v * dt) ** 2
        s2w += (w * dt) ** 2
        dth = params.omega_slip * sw + k * params.omega_slip_sigma * math.sqrt(s2w)
        lat += abs(v) * dt * dth
    tube = params.v_slip * s + k * params.v_slip_sigma * math.sqrt(s2v) + lat
    yaw = params.omega_slip * sw + k * params.omega_slip_sigma * math.sqrt(s2w)
    return FilterContext(t0_s=len(pending) * dt, tube_m=tube, yaw_rad=yaw, travel_m=s, movers=movers_now,
                         pose_error_m=pose_error_m, yaw_error_rad=yaw_error_rad)


def bounds_for(disturbances, *, resolution_m: float, sigmas: float = 3.0,
               base: SafetyFilterParams = SafetyFilterParams()) -> SafetyFilterParams:
    """The filter's bounds for a robot with ``disturbances`` (a
    :class:`~core.control.disturbances.Disturbances`: what the robot's own datasheet says of its
    localiser, drive and sensors), ``sigmas`` standard deviations for each Gaussian:

    * pose: the radial error of the two per-axis deviations at the same tail as ``sigmas`` one-
      dimensional deviations (3: 0.27 %; the Rayleigh quantile ``sigma sqrt(2 ln(1 / 0.0027))``,
      3.44 sigma), the heading at ``sigmas`` deviations;
    * slip: the bias bounds as they are, the per-period noise deviations as they are;
    * range noise: the cell a sensed square may land in off its true one (one cell, diagonal,
      once ``sigmas`` deviations exceed half a cell), and the movers' position noise;
    * small obstacles: their detection range as the blind range.
    """
    from math import erf, log, sqrt

    d = disturbances
    tail = 1.0 - erf(sigmas / sqrt(2.0))
    radial = sqrt(2.0 * log(1.0 / tail)) if tail > 0 else sigmas
    p, a, sg = d.pose, d.actuation, d.sensing
    shift = max(0, math.ceil((sigmas * sg.range_sigma_m - 0.5 * resolution_m) / resolution_m - 1e-12)) \
        if sg.range_sigma_m else 0
    from dataclasses import replace

    return replace(
        base,
        pose_error_m=radial * p.sigma_xy_m,
        yaw_error_rad=sigmas * p.sigma_yaw_rad,
        v_slip=a.v_bias,
        omega_slip=a.omega_bias,
        v_slip_sigma=a.v_slip_sigma,
        omega_slip_sigma=a.omega_slip_sigma,
        sigmas=sigmas,
        range_error_m=math.sqrt(2.0) * resolution_m * shift,
        mover_error_m=radial * sg.mover_sigma_m,
        # a small obstacle enters the known map as the cells its disc overlaps: their squares may
        # reach a cell diagonal nearer than the disc itself
        blind_range_m=max(d.small.detect_m - math.sqrt(2.0) * resolution_m, 1e-3) if d.small.active else 0.0,
    )
