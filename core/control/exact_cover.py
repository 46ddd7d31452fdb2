"""The exact cover between two of the simulator's collision checks (:func:`core.control.simulate.simulate`):
the robot on its closed-form arc and the movers moving linearly, proved free of contact by the
1-Lipschitz bounds of clearance, or the first contact found."""

from __future__ import annotations

import math

import numpy as np

from ..grid import GridMap

__all__: list[str] = []


def _arc_point(x: float, y: float, th: float, v: float, w: float, t: float) -> tuple[float, float]:
    """Position after ``t`` seconds of constant ``(v, w)`` from ``(x, y, th)`` (the closed-form arc)."""
    phi = w * t
    s = v * t
    if abs(phi) < 1e-6:
        f, g = 1.0 - phi * phi / 6.0, phi / 2.0 - phi ** 3 / 24.0
    else:
        f, g = math.sin(phi) / phi, (1.0 - math.cos(phi)) / phi
    c0, s0 = math.cos(th), math.sin(th)
    return x + s * (c0 * f - s0 * g), y + s * (s0 * f + c0 * g)


def _between(static_at, a_pose: np.ndarray, v: float, w: float, h: float, c_a: float, c_b: float,
             movers_a: np.ndarray, movers_b: np.ndarray, radii: np.ndarray, radius: float,
             tol_m: float = 1e-3, b_xy: np.ndarray | None = None) -> tuple[float | None, float, float]:
    """Cover the stretch between two collision checks: the robot on its arc from ``a_pose`` for
    ``h`` seconds (to ``b_xy``), the movers linearly from ``movers_a`` to ``movers_b``.
    ``static_at(point)`` is the exact static clearance [m] (a GridMap's ``clearance_at``, or
    :meth:`World.true_static_clearance`).

    Static clearance is 1-Lipschitz in position and the robot moves ``|v| dt`` metres in ``dt``, so
    over a piece of arc length ``L`` with end clearances ``c0, c1`` it stays above
    ``(c0 + c1 - L) / 2``; the distance to a mover is Lipschitz with the relative speed. A piece
    whose bound is below ``radius`` is halved and its midpoint sampled, until the bound clears it
    or the piece is shorter than ``tol_m`` of motion (its samples decide). Returns ``(u, cs, cm)``:
    ``u`` in (0, 1) the fraction of the stretch at the first colliding sample and the static and
    moving clearances there, or ``(None, inf, inf)`` when the stretch is free.
    """
    if isinstance(static_at, GridMap):
        static_at = static_at.clearance_at
    speed = abs(v)
    k = len(radii)
    x0, y0, th0 = float(a_pose[0]), float(a_pose[1]), float(a_pose[2])
    r = radius - 1e-9
    if not k and 0.5 * (c_a + c_b - speed * h) >= r:
        return None, math.inf, math.inf  # the usual case: nothing near

    def robot_at(u: float) -> np.ndarray:
        return np.array(_arc_point(x0, y0, th0, v, w, u * h))

    def mover_dist(u: float, p: np.ndarray) -> np.ndarray:
        m = movers_a + u * (movers_b - movers_a)
        return np.hypot(m[:, 0] - p[0], m[:, 1] - p[1]) - radii

    pb = robot_at(1.0) if b_xy is None else np.asarray(b_xy, dtype=np.float64)
    none = np.zeros(0)  # no movers: never read (every use below is behind ``k``)
    m0 = mover_dist(0.0, np.array([x0, y0])) if k else none
    m1 = mover_dist(1.0, pb) if k else none
    mv = np.hypot(*(movers_b - movers_a).T) / h if k else none
    stack = [(0.0, 1.0, c_a, c_b, m0, m1)]  # earliest piece on top
    while stack:
        u0, u1, s0, s1, ma, mb = stack.pop()
        dur = (u1 - u0) * h
        ok_s = 0.5 * (s0 + s1 - speed * dur) >= r
        ok_m = (not k) or bool((0.5 * (ma + mb - (speed + mv) * dur) >= r).all())
        if ok_s and ok_m:
            continue
        reach = (speed + (float(mv.max()) if k else 0.0)) * dur
        if reach <= tol_m:
            continue  # both ends are free samples and nothing moves more than tol_m in between
        um = 0.5 * (u0 + u1)
        pm = robot_at(um)
        sm = float(static_at(pm))
        mm = mover_dist(um, pm) if k else none
        if sm < r or (k and float(mm.min()) < r):
            return um, sm, (float(mm.min()) if k else math.inf)
        stack.append((um, u1, sm, s1, mm, mb))
        stack.append((u0, um, s0, sm, ma, mm))
    return None, math.inf, math.inf
