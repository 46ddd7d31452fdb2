"""The compiled half of the Q-learning repair for an oriented footprint: numba kernels only.

:mod:`core.safety.qlearning_oriented` describes the method. A state is a cell of the learning
window and a heading bin, ``s = (y * w + x) * bins + k`` (window cells); its actions are the
lattice's primitives from bin ``k`` (:mod:`core.planners.lattice`, in table order) followed by the
two turns in place (``k - 1``, ``k + 1``), ``A`` actions per state (unused slots collide). The
collision check of a primitive is the lattice's own swept mask against the whole map's row sums
(exact at the poses, conservative between), a turn in place is allowed only where the
circumscribed disc about the rotation centre is clear (it then meets nothing at any heading).

Eq 13-15 as in :mod:`core.safety._qkernels`: deterministic transitions, a collision stays where it
is and pays ``reward_collision``, entering the sub-goal state pays ``reward_goal`` and ends the
episode; every other step pays ``-step_cost - distance_weight * d_goal - clearance_weight *
max(0, clearance_target - clearance)``, the clearance being the footprint's (exact polygon to
obstacle squares, capped at the target) at the state entered.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..clearance.polygon import spans_hit
from ._qkernels import _rand, _splitmix64

__all__ = ["oriented_transitions", "oriented_solve"]


@njit(cache=True, nogil=True)
def oriented_transitions(field, sums, pad, x0, y0, w, h, bins, n_act, prim_first, prim_dx, prim_dy, prim_k1,
                         prim_len, sw_spans, sw_off, r_in, r_circ, delta, clear, gx, gy, step_cost, distance_weight,
                         clearance_weight, clearance_target):
    """Eq 13-14 tabulated over (window cell, heading bin): ``(next state, reward)`` per state and
    action (next state -1: a collision). ``field`` is the map's centre-to-square clearance [cells]
    with the map edge as an obstacle (:func:`core.planners.lattice.border_field`), ``sums``/``pad``
    its occupancy's padded row sums, ``(x0, y0)`` the window's lower-left cell on the map, ``w x h``
    its size, ``clear`` ``(w * h * bins,)`` the footprint's clearance [cells] at each state (capped
    at ``clearance_target``), ``(gx, gy)`` the sub-goal in window cells (the distance term)."""
    n = w * h * bins
    nxt = np.full((n, n_act), -1, np.int32)
    rew = np.zeros((n, n_act), np.float64)
    enter = np.empty(n, np.float64)
    for ly in range(h):
        for lx in range(w):
            d = math.sqrt(float((lx - gx) * (lx - gx) + (ly - gy) * (ly - gy)))
            base = -step_cost - distance_weight * d
            for k in range(bins):
                s = (ly * w + lx) * bins + k
                short = clearance_target - clear[s]
                enter[s] = base - clearance_weight * short if short > 0.0 else base
    far = r_circ + delta + 1e-9
    for ly in range(h):
        for lx in range(w):
            x, y = lx + x0, ly + y0
            fc = field[y, x]
            if fc < r_in - 1e-9:
                continue  # no heading fits here: never entered
            c = ly * w + lx
            for k in range(bins):
                s = c * bins + k
                a = 0
                for p in range(prim_first[k], prim_first[k + 1]):
                    nlx, nly = lx + prim_dx[p], ly + prim_dy[p]
                    if 0 <= nlx < w and 0 <= nly < h:
                        fn = field[nly + y0, nlx + x0]
                        ok = fn >= r_in - 1e-9
                        if ok and min(fc, fn) - 0.5 * prim_len[p] <= far:
                            ok = not spans_hit(sums, pad, sw_spans, sw_off[p], sw_off[p + 1], x, y)
                        if ok:
                            t = (nly * w + nlx) * bins + prim_k1[p]
                            nxt[s, a] = t
                            rew[s, a] = enter[t]
                    a += 1
                if fc > r_circ + 1e-9:  # the circumscribed disc is clear: turn in place either way
                    for dk in (-1, 1):
                        t = c * bins + (k + dk) % bins
                        nxt[s, n_act - 2 + (dk + 1) // 2] = t
                        rew[s, n_act - 2 + (dk + 1) // 2] = enter[t]
    return nxt, rew


@njit(cache=True, nogil=True)
def _reachable(nxt, start, goal):
    n = nxt.shape[0]
    seen = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int32)
    queue[0] = start
    seen[start] = True
    head, tail = 0, 1
    while head < tail:
        s = queue[head]
        head += 1
        if s == goal:
            return True
        for a in range(nxt.shape[1]):
            t = nxt[s, a]
            if t >= 0 and not seen[t]:
                seen[t] = True
                queue[tail] = t
                tail += 1
    return False


@njit(cache=True, nogil=True)
def _steps_to_goal(nxt, goal):
    """``(n,)`` the fewest steps from each state to ``goal`` over the tabulated moves (-1: never),
    by a breadth-first search backwards from the goal."""
    n, na = nxt.shape
    deg = np.zeros(n + 1, np.int64)
    for s in range(n):
        for a in range(na):
            t = nxt[s, a]
            if t >= 0:
                deg[t + 1] += 1
    for i in range(n):
        deg[i + 1] += deg[i]
    src = np.empty(deg[n], np.int32)
    fill = deg[:n].copy()
    for s in range(n):
        for a in range(na):
            t = nxt[s, a]
            if t >= 0:
                src[fill[t]] = s
                fill[t] += 1
    d = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int32)
    d[goal] = 0
    queue[0] = goal
    head, tail = 0, 1
    while head < tail:
        t = queue[head]
        head += 1
        for i in range(deg[t], deg[t + 1]):
            s = src[i]
            if d[s] < 0:
                d[s] = d[t] + 1
                queue[tail] = s
                tail += 1
    return d


@njit(cache=True, nogil=True)
def _init_q(nxt, rew, goal, gamma, step_cost, r_goal, r_col):
    """Optimistic table from the fewest steps ``d`` to the sub-goal state (:func:`_steps_to_goal`,
    through the walls): ``V0(d) = -step_cost (1 + gamma + ... + gamma^(d - 2)) + gamma^(d - 1) r_goal``,
    the return of a route of ``d`` steps that pays only ``step_cost``; a state that cannot reach the
    goal gets ``-step_cost / (1 - gamma)``. A real route is at least that long and pays the distance
    and clearance terms too, so ``V0 >= V*``: the greedy agent first follows a shortest route and
    learns where the clearance costs more. ``Q0(s, a) = r(s, a) + gamma V0(s')`` (``r_goal`` into the
    goal; a collision stays: ``r_col + gamma V0(s)``)."""
    n, na = nxt.shape
    d = _steps_to_goal(nxt, goal)
    dmax = 0
    for s in range(n):
        dmax = max(dmax, d[s])
    v = np.empty(dmax + 1, np.float64)
    v[0] = 0.0
    if dmax >= 1:
        v[1] = r_goal
    for k in range(2, dmax + 1):
        v[k] = -step_cost + gamma * v[k - 1]
    never = -step_cost / (1.0 - gamma)
    q = np.empty(nxt.shape, np.float64)
    for s in range(n):
        vs = v[d[s]] if d[s] >= 0 else never
        for a in range(na):
            t = nxt[s, a]
            if t < 0:
                q[s, a] = r_col + gamma * vs
            elif t == goal:
                q[s, a] = r_goal
            else:
                q[s, a] = rew[s, a] + gamma * (v[d[t]] if d[t] >= 0 else never)
    return q


@njit(cache=True, nogil=True)
def _greedy(q, nxt, start, goal, out):
    """The greedy route from ``start`` (first best action): ``(m, status)``, ``out[:m]`` its
    states; status 0 reached the goal, 1 collided, 2 revisited a state."""
    n, na = q.shape
    seen = np.zeros(n, np.bool_)
    s = start
    out[0] = s
    m = 1
    seen[s] = True
    while s != goal:
        a = 0
        for b in range(1, na):
            if q[s, b] > q[s, a]:
                a = b
        t = nxt[s, a]
        if t < 0:
            return m, 1
        if seen[t]:
            return m, 2
        seen[t] = True
        out[m] = t
        m += 1
        s = t
    return m, 0


@njit(cache=True, nogil=True)
def _same(a, b, m):
    for i in range(m):
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True, nogil=True)
def oriented_solve(nxt, rew, start, goal, w, bins, step_cost, distance_weight, gamma, reward_goal, reward_collision,
                   alpha, epsilon, epsilon_decay, epsilon_min, episodes, max_steps, seed, check_every, patience,
                   heuristic_init):
    """Eq 15 over at most ``episodes`` episodes from ``start`` (epsilon-greedy, ties broken at
    random by a private xorshift64* stream from ``seed``), stopping once the greedy route, rolled
    out every ``check_every`` episodes, has reached the goal unchanged at ``patience`` checks in a
    row. ``(ok, route states, status, episodes run, returns)``; ``ok`` False: the goal cannot be
    reached in the window (nothing learned)."""
    n, na = nxt.shape
    buf = np.empty(n + 1, np.int32)
    if not _reachable(nxt, start, goal):
        return False, buf[:0], 1, 0, np.zeros(0)
    if heuristic_init:
        q = _init_q(nxt, rew, goal, gamma, step_cost, reward_goal, reward_collision)
    else:
        q = np.zeros((n, na), np.float64)
    state = _splitmix64(np.uint64(seed))
    if state == np.uint64(0):
        state = np.uint64(0x9E3779B97F4A7C15)
    returns = np.zeros(episodes, np.float64)
    prev = np.empty(n + 1, np.int32)
    prev_len = -1
    stable = 0
    eps = epsilon
    ran = episodes
    for e in range(episodes):
        s = start
        g = 0.0
        for _t in range(max_steps):
            state, u = _rand(state)
            if u < eps:
                state, u = _rand(state)
                a = min(int(u * na), na - 1)
            else:
                best = q[s, 0]
                a = 0
                ties = 1
                for b in range(1, na):
                    v = q[s, b]
                    if v > best:
                        best = v
                        a = b
                        ties = 1
                    elif v == best:
                        ties += 1
                        state, u = _rand(state)
                        if u * ties < 1.0:
                            a = b
            t = nxt[s, a]
            done = False
            if t < 0:
                r = reward_collision
                t = s
            elif t == goal:
                r = reward_goal
                done = True
            else:
                r = rew[s, a]
            target = r
            if not done:
                vmax = q[t, 0]
                for b in range(1, na):
                    vmax = max(vmax, q[t, b])
                target = r + gamma * vmax
            q[s, a] += alpha * (target - q[s, a])  # Eq 15
            g += r
            s = t
            if done:
                break
        returns[e] = g
        eps = max(eps * epsilon_decay, epsilon_min)
        if check_every > 0 and (e + 1) % check_every == 0:
            m, status = _greedy(q, nxt, start, goal, buf)
            if status == 0 and m == prev_len and _same(buf, prev, m):
                stable += 1
            else:
                stable = 1 if status == 0 else 0
            prev[:m] = buf[:m]
            prev_len = m if status == 0 else -1
            if stable >= patience:
                ran = e + 1
                break
    m, status = _greedy(q, nxt, start, goal, buf)
    return True, buf[:m].copy(), status, ran, returns[:ran]
