"""The compiled half of Q-learning re-planning (Sec 2.3, Eq 11-15): numba kernels only.

:mod:`core.safety.qlearning` describes the method; this file holds what runs without the GIL:
Eq 13-14 tabulated (:func:`transitions`), the optimistic initial table, the learning loop with
Eq 15 (:func:`_learn` on the tables of :func:`_learning_tables`, its row update :func:`update_row`),
the greedy rollout, the reachability and safe-route checks, one segment start to finish
(:func:`solve`) and the loop cutter of :func:`~core.safety.qlearning.remove_loops` (:func:`kept_nodes`).

**No tables as globals.** The move tables a kernel needs (which inner-ring cells a move requires
free, the moves' offsets, the inner ring's offsets; :class:`core.safety._qparams.MoveTables`) are
built from the planners' one legality rule in another file, so every kernel takes them as
arguments: numba freezes a global array into the cached machine code, and a cached kernel must
never run with a table from an older source. This file imports nothing of spraypath.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic
from numba.typed import Dict

__all__ = ["transitions", "safe_route_exists", "solve", "kept_nodes", "update_row", "update_row_reference"]


@njit(cache=True, nogil=True)
def _splitmix64(x):
    x = x + np.uint64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True, inline="always")
def _bits(x):
    """xorshift64* as :func:`_rand`, the draw as its 53-bit integer ``k``: :func:`_rand`'s float is
    exactly ``k / 2**53``, so ``u < eps`` is ``k < ceil(eps * 2**53)`` and ``int(u * 8)`` is
    ``k >> 50`` (scaling by powers of 2 is exact)."""
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    return x, (x * np.uint64(0x2545F4914F6CDD1D)) >> np.uint64(11)


@njit(cache=True, nogil=True)
def _rand(x):
    """xorshift64*: the next state after the uint64 ``x`` and a float in [0, 1) drawn from it."""
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    return x, float((x * np.uint64(0x2545F4914F6CDD1D)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True)
def _ring_mask(blocked, x, y, ring_dx, ring_dy):
    """Bit ``j`` set when inner-ring cell ``j`` of ``(x, y)`` (offset ``(ring_dx[j], ring_dy[j])``,
    the order of ``INNER_RING``) is blocked or off the window."""
    h, w = blocked.shape
    r = 0
    for j in range(8):
        nx = x + ring_dx[j]
        ny = y + ring_dy[j]
        if nx < 0 or ny < 0 or nx >= w or ny >= h or blocked[ny, nx]:
            r |= 1 << j
    return r


@njit(cache=True, nogil=True)
def transitions(blocked, clear, gx, gy, step_cost, distance_weight, clearance_weight, clearance_target,
                required, dx, dy, ring_dx, ring_dy):
    """Eq 13 and Eq 14 tabulated: next state (-1 = collision) and reward of each (cell, action).

    A move is legal by the planners' rule (``required``, per action the inner-ring bits that must be
    free, from :func:`~core.planners.neighbourhoods.legality_masks`), with the window's edge as the
    map's edge; action ``a`` moves by ``(dx[a], dy[a])`` (:class:`~core.safety._qparams.MoveTables`)."""
    h, w = blocked.shape
    n = h * w
    nxt = np.full((n, 8), -1, np.int32)
    rew = np.zeros((n, 8), np.float64)
    enter = np.empty(n, np.float64)  # Eq 14's "otherwise" reward, charged on the cell entered
    for y in range(h):
        for x in range(w):
            d = math.sqrt(float((x - gx) * (x - gx) + (y - gy) * (y - gy)))
            short = clearance_target - clear[y, x]
            r = -step_cost - distance_weight * d
            if short > 0.0:
                r -= clearance_weight * short
            enter[y * w + x] = r
    for y in range(h):
        for x in range(w):
            if blocked[y, x]:
                continue
            s = y * w + x
            ring = _ring_mask(blocked, x, y, ring_dx, ring_dy)
            for a in range(8):
                if ring & required[a]:
                    continue  # into an obstacle or off the window, or a diagonal past a blocked corner
                t = (y + dy[a]) * w + x + dx[a]
                nxt[s, a] = t
                rew[s, a] = enter[t]
    return nxt, rew


@njit(cache=True, nogil=True)
def _init_q(nxt, rew, goal, width, gamma, step_cost, lam, r_goal, r_col):
    """Optimistic Q-table from the obstacle-free, clearance-free straight run to the goal.

    ``V0(k)`` for a cell ``k`` king moves (Chebyshev distance) from the goal: ``V0(1) = r_goal``,
    ``V0(k) = -step_cost - lam * (k - 1) + gamma * V0(k - 1)`` (the cell entered next is at
    least ``k - 1`` cells from the goal, and its Euclidean distance is at least that). Every real
    route is at least as long and pays at least as much, so ``V0 >= V*``: the table is optimistic,
    and the greedy agent heads for the goal and learns where walls and clearance cost more.
    ``Q0(s, a) = r(s, a) + gamma * V0(s')``, with ``s' = s`` and ``r = r_col`` on a collision.
    """
    n = nxt.shape[0]
    gx = goal % width
    gy = goal // width
    kmax = 0
    cheb = np.empty(n, np.int64)
    for s in range(n):
        k = max(abs(s % width - gx), abs(s // width - gy))
        cheb[s] = k
        if k > kmax:
            kmax = k
    v = np.zeros(kmax + 1, np.float64)
    if kmax >= 1:
        v[1] = r_goal
    for k in range(2, kmax + 1):
        v[k] = -step_cost - lam * (k - 1) + gamma * v[k - 1]
    q = np.zeros((n, 8), np.float64)
    for s in range(n):
        for a in range(8):
            t = nxt[s, a]
            if t < 0:
                q[s, a] = r_col + gamma * v[cheb[s]]
            elif t == goal:
                q[s, a] = r_goal
            else:
                q[s, a] = rew[s, a] + gamma * v[cheb[t]]
    return q


@njit(cache=True, nogil=True)
def _reachable(nxt, start, goal):
    """Breadth-first search over the tabulated moves: True if ``goal`` is reachable from ``start``."""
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
        for a in range(8):
            t = nxt[s, a]
            if t >= 0 and not seen[t]:
                seen[t] = True
                queue[tail] = t
                tail += 1
    return False


@njit(cache=True, nogil=True)
def safe_route_exists(blocked, clear, thr, sx, sy, gx, gy, required, dx, dy, ring_dx, ring_dy):
    """Breadth-first search over legal king moves (no corner cutting past ``blocked``; the move
    tables as in :func:`transitions`) that enter only cells with ``clear > thr`` (the goal
    excepted): True if one joins start to goal."""
    h, w = blocked.shape
    seen = np.zeros((h, w), np.bool_)
    qx = np.empty(h * w, np.int32)
    qy = np.empty(h * w, np.int32)
    qx[0], qy[0] = sx, sy
    seen[sy, sx] = True
    head, tail = 0, 1
    while head < tail:
        x, y = qx[head], qy[head]
        head += 1
        if x == gx and y == gy:
            return True
        ring = _ring_mask(blocked, x, y, ring_dx, ring_dy)
        for a in range(8):
            if ring & required[a]:
                continue
            nx, ny = x + dx[a], y + dy[a]
            if seen[ny, nx]:
                continue
            if clear[ny, nx] <= thr and not (nx == gx and ny == gy):
                continue
            seen[ny, nx] = True
            qx[tail], qy[tail] = nx, ny
            tail += 1
    return False


@njit(cache=True, nogil=True)
def _learning_tables(nxt, rew, goal, r_goal):
    """:func:`transitions`' tables as :func:`_learn` reads them: ``step[8 s + a]`` the state action
    ``a`` leads to from ``s``, a collision staying at ``s`` (Eq 13: a legal move never stays, so
    ``step == s`` is a collision), and ``enter[t]`` the reward of entering cell ``t`` by a legal move
    (Eq 14: it depends on the cell entered only, ``rew[s, a]`` for every legal ``(s, a)`` into ``t``;
    ``r_goal`` for the goal). One flat ``int32`` table and one per cell instead of two ``(n, 8)`` ones."""
    n = nxt.shape[0]
    step = np.empty(n * 8, np.int32)
    enter = np.zeros(n, np.float64)
    for s in range(n):
        for a in range(8):
            t = nxt[s, a]
            if t < 0:
                step[s * 8 + a] = s
            else:
                step[s * 8 + a] = t
                enter[t] = rew[s, a]
    enter[goal] = r_goal
    return step, enter


@njit(cache=True, nogil=True)
def _greedy(code, step, start, goal, seen, out):
    """Greedy rollout from ``start`` along the first best action of each state (``code[s] & 7``,
    kept by :func:`_learn`; ``step`` from :func:`_learning_tables`), into the caller's buffers:
    ``out[:m]`` is the route. Returns ``(m, status)``: 0 reached the goal, 1 collision, 2 revisited a
    cell. ``seen`` must be all False and is left so."""
    s = start
    out[0] = s
    m = 1
    seen[s] = True
    status = 0
    while s != goal:
        t = step[s * 8 + (code[s] & 7)]
        if t == s:
            status = 1
            break
        if seen[t]:
            status = 2
            break
        seen[t] = True
        out[m] = t
        m += 1
        s = t
    for i in range(m):
        seen[out[i]] = False
    return m, status


@njit(cache=True, nogil=True)
def _thin(ids, lens, eps, n):
    """Keep every other stored route (in place, valid points only); returns how many remain."""
    half = 0
    for i in range(0, n, 2):
        for j in range(lens[i]):
            ids[half, j] = ids[i, j]
        lens[half] = lens[i]
        eps[half] = eps[i]
        half += 1
    return half


@njit(cache=True, nogil=True)
def _store(ids, lens, eps, k, e, traj, m):
    """Write trajectory ``traj[:m]`` (window state ids) of episode ``e`` into slot ``k``, subsampled
    to the buffer's width (ends kept). Only the valid points are written: :func:`_cells` pads."""
    max_pts = ids.shape[1]
    n = m if m <= max_pts else max_pts
    if m <= max_pts:
        for i in range(n):
            ids[k, i] = traj[i]
    else:
        for i in range(n):
            ids[k, i] = traj[int(round(i * (m - 1) / (max_pts - 1)))]
    lens[k] = n
    eps[k] = e


@njit(cache=True, nogil=True)
def _cells(ids, lens, n, width, x0, y0):
    """The first ``n`` stored routes as grid cells ``[x, y]`` (window offset added), zero-padded past
    each one's length to the longest: ``(n, P, 2)``, ``P = max(lens[:n])``."""
    p = 0
    for k in range(n):
        p = max(p, lens[k])
    out = np.zeros((n, p, 2), np.int32)
    for k in range(n):
        for i in range(lens[k]):
            v = ids[k, i]
            y = v // width
            out[k, i, 0] = v - y * width + x0
            out[k, i, 1] = y + y0
    return out


# ---------------------------------------------------------------------------------------------
# Eq 15's row update as one vector operation (update_row, a numba intrinsic)
# ---------------------------------------------------------------------------------------------
# In the file of _learn, its one caller (numba's own cache keys a kernel on its file; spraypath's
# cache folder is keyed on every source as well, core/_numba_cache.py).
#
# One Q-learning update of a Q-table row and the row's greedy summary, as one vector operation.
#
# :func:`update_row` is the inner step of :func:`_learn` (Eq 15): it sets
# ``q[s, a] = old + alpha * (target - old)`` and returns, for the updated row, the maximum over the 8
# actions, the first action holding it, and whether any value equals the running maximum of the
# values before it (a *tie*, where the greedy choice has to draw from the generator). It is a numba
# intrinsic written in LLVM IR: the row (8 doubles) is loaded once as a vector *before* the store,
# the new value is blended into the register (a lane mask from comparing the action with the lane
# numbers: no variable-index insert, which x86 code generation does through the stack, a narrow
# store and a wide reload that cannot be forwarded), and the maximum and the tie test are a 3-step
# prefix maximum over the lanes. The plain loop (store, then reload and scan the row element by
# element) gives the same values; this form avoids reloading a row just written (a wide load the
# processor cannot forward from the narrower store) and some 50 scalar instructions per learning
# step: on the learning runs of the 10 paper maps, 20 ns per step became 15 ns (insert through the
# stack), then 0.73x of that with the blend (same run, interleaved). ``tests/test_qlearning.py``
# checks it against the plain loop, :func:`update_row_reference`, on random rows, ties included; the
# repairs stay the same bit for bit.
#
# Semantics, the plain loop's: ``max`` is the maximum (the plain loop keeps the first maximal entry,
# this one may keep a later equal one: the same number, only a zero's sign could differ);
# ``argmax`` is the first index
# whose value equals the maximum, which is the plain loop's choice whenever ``tie`` is False (then
# the maximum is unique); ``tie`` is ``any(row[b] == max(row[:b]) for b in 1..7)``.


def _update_row(typingctx, q, s, a, alpha, target):
    """``q[s, a] += alpha * (target - q[s, a])``; returns ``(max, argmax, tie)`` of row ``s`` after it.

    ``q`` is a C-contiguous ``(n, 8)`` float64 array; ``s`` and ``a`` are integers (``0 <= a < 8``,
    not checked, as in the plain loop with bounds checks off); ``alpha`` and ``target`` floats."""
    if not (isinstance(q, types.Array) and q.ndim == 2 and q.dtype == types.float64 and q.layout == "C"):
        return None
    sig = types.Tuple((types.float64, types.int64, types.boolean))(q, s, a, alpha, target)

    def codegen(context, builder, signature, args):
        q_ty, s_ty, a_ty, alpha_ty, target_ty = signature.args
        ary = context.make_array(q_ty)(context, builder, args[0])
        row = context.cast(builder, args[1], s_ty, types.intp)
        col = context.cast(builder, args[2], a_ty, types.intp)
        al = context.cast(builder, args[3], alpha_ty, types.float64)
        tg = context.cast(builder, args[4], target_ty, types.float64)
        f64 = ir.DoubleType()
        v8 = ir.VectorType(f64, 8)
        i32 = ir.IntType(32)
        i8 = ir.IntType(8)
        base = builder.gep(ary.data, [builder.mul(row, ir.Constant(row.type, 8))])
        v = builder.load(builder.bitcast(base, v8.as_pointer()), align=8)
        cell = builder.gep(base, [col])
        old = builder.load(cell)
        new = builder.fadd(old, builder.fmul(al, builder.fsub(tg, old)))  # Eq 15, same operations
        builder.store(new, cell)

        def splat(x, vty):  # every lane x
            und = ir.Constant(vty, ir.Undefined)
            return builder.shuffle_vector(builder.insert_element(und, x, ir.Constant(i32, 0)), und,
                                          ir.Constant(ir.VectorType(i32, 8), [0] * 8))

        vcol = ir.VectorType(col.type, 8)  # lane a <- new, by a mask (lane number == a), not a variable insert
        lane = builder.icmp_unsigned("==", ir.Constant(vcol, list(range(8))), splat(col, vcol))
        v = builder.select(lane, splat(new, v8), v)

        ninf = ir.Constant(v8, [float("-inf")] * 8)

        def shift(x, k):  # lane i <- lane i - k, -inf shifted in
            return builder.shuffle_vector(x, ninf, ir.Constant(ir.VectorType(i32, 8), [i - k if i >= k else 8 for i in range(8)]))

        pre = v  # inclusive prefix maximum
        for k in (1, 2, 4):
            sh = shift(pre, k)
            pre = builder.select(builder.fcmp_ordered(">", sh, pre), sh, pre)
        before = shift(pre, 1)  # maximum of the lanes before each lane (-inf for lane 0)
        tie = builder.icmp_unsigned("!=", builder.bitcast(builder.fcmp_ordered("==", v, before), i8), ir.Constant(i8, 0))
        best = builder.extract_element(pre, ir.Constant(i32, 7))
        hits = builder.bitcast(builder.fcmp_ordered("==", v, splat(best, v8)), i8)
        cttz = builder.module.declare_intrinsic("llvm.cttz", [i8], fnty=ir.FunctionType(i8, [i8, ir.IntType(1)]))
        first = builder.zext(builder.call(cttz, [hits, ir.Constant(ir.IntType(1), 0)]), ir.IntType(64))
        return context.make_tuple(builder, signature.return_type, [best, first, tie])

    return sig, codegen


update_row: Any = intrinsic(_update_row)
"""``update_row(q, s, a, alpha, target) -> (max, argmax, tie)``, callable from numba code only;
equal to :func:`update_row_reference`."""


def update_row_reference(q, s, a, alpha, target):
    """Eq 15 on row ``s`` of the Q-table, as a plain loop: what :func:`update_row` computes.

    Eq 15 is ``Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))``; the caller
    passes ``target = r + gamma * max_a' Q(s', a')`` (just ``r`` on entering the sub-goal, which
    is terminal). Then the updated row's greedy summary, which :func:`_learn` keeps per state:

    * ``max``: ``max_b Q(s, b)``;
    * ``argmax``: the first action holding it (the greedy rollout's choice);
    * ``tie``: some ``Q(s, b)`` equals the maximum of ``Q(s, 0..b-1)``, where the epsilon-greedy
      choice must draw from the generator to break the tie.

    Returns ``(max, argmax, tie)``. Plain Python on a float64 ``(n, 8)`` array (``q`` is updated in
    place); numba compiles it unchanged. Readable, and the oracle of :func:`update_row`'s tests.
    """
    old = q[s, a]
    q[s, a] = old + alpha * (target - old)  # Eq 15
    best = q[s, 0]
    argmax = 0
    tie = False
    for b in range(1, 8):
        v = q[s, b]
        if v == best:
            tie = True
        if v > best:
            best = v
            argmax = b
    return best, argmax, tie


@njit(cache=True, nogil=True, inline="always")
def _scan(q, s, vmax, code):
    """Row ``s`` of ``q``: its maximum, the first action holding it (the greedy rollout's choice, and
    the learning step's when no value ties), and whether any value equals the running maximum of the
    values before it (a tie, where :func:`_learn`'s greedy choice draws from the generator), as
    ``vmax[s]`` and ``code[s]`` = the action + 8 for a tie. The initial summary; each update then
    comes from :func:`update_row`."""
    best = q[s, 0]
    a = 0
    t = False
    for b in range(1, 8):
        v = q[s, b]
        t |= v == best
        gt = v > best
        a = b if gt else a
        best = v if gt else best
    vmax[s] = best
    code[s] = a + (8 if t else 0)


@njit(cache=True, nogil=True)
def _learn(
    step, enter, start, goal, episodes, max_steps, alpha, gamma, eps0, eps_decay, eps_min,
    r_goal, r_col, seed, n_keep, max_pts, width, x0, y0, check_every, patience, q0, n_gkeep,
):
    """Eq 15 over at most ``episodes`` episodes from ``start``, on the tables of
    :func:`_learning_tables` (``step``, ``enter``).

    ``q0`` is the initial Q-table (updated in place). Returns ``(q, returns, lengths, tr_pts, tr_len,
    tr_ep, n_tr, ran, g_pts, g_len, g_ep, vmax, code)``. Every ``check_every``
    episodes (0 = never) the greedy route is rolled out; learning stops once it has reached the
    goal along the same route at ``patience`` checks in a row (``ran`` episodes were run). The
    trace keeps at most ``n_keep`` evenly spaced episodes: every ``stride``-th one, and when the
    buffer is full every other kept one is dropped and the stride doubles; the last episode is
    always kept. Trajectories are written as grid cells (window offset ``x0, y0`` added). The
    greedy routes of the checks are kept the same way (at most ``n_gkeep``, the last check always
    kept), each with the index of the episode after which it was rolled out: ``(g_pts, g_len, g_ep)``
    are returned after ``ran``. ``vmax`` is the final table's maximum per state and ``code & 7`` its
    first best action (what the greedy rollout and the policy read).
    """
    q = q0
    # Per state, kept up to date with q (only row s changes at a step, and it is rescanned then):
    # vmax = max_a Q(s, a); code = the first action with that value, + 8 when some Q(s, b) equals
    # the maximum of Q(s, 0..b-1) (a tie: the greedy choice must draw, see _scan). The greedy step
    # then reads one byte instead of scanning the row on the path from one state to the next.
    vmax = np.empty(q.shape[0], np.float64)
    code = np.empty(q.shape[0], np.uint8)
    for s in range(q.shape[0]):
        _scan(q, s, vmax, code)
    returns = np.zeros(episodes, np.float64)
    lengths = np.zeros(episodes, np.int32)
    n_keep = min(n_keep, episodes)
    max_pts = min(max_pts, max_steps + 1)
    tr_ids = np.empty((n_keep, max_pts), np.int32)  # state ids; cells at the end (_cells)
    tr_len = np.zeros(n_keep, np.int32)
    tr_ep = np.zeros(n_keep, np.int32)
    n_tr = 0
    stride = 1
    traj = np.empty(max_steps + 1, np.int32)
    state = _splitmix64(np.uint64(seed))
    if state == np.uint64(0):
        state = np.uint64(0x9E3779B97F4A7C15)
    n_checks = episodes // check_every if check_every > 0 else 0
    n_gkeep = min(n_gkeep, n_checks)
    g_ids = np.empty((n_gkeep, max_pts), np.int32)
    g_len = np.zeros(n_gkeep, np.int32)
    g_ep = np.zeros(n_gkeep, np.int32)
    n_g = 0
    g_stride = 1
    g_cur = np.empty(q.shape[0] + 1, np.int32)  # greedy route of this check (buffers swap per check)
    g_prev = np.empty(q.shape[0] + 1, np.int32)  # and of the previous one
    g_seen = np.zeros(q.shape[0], np.bool_)
    prev_len = 0
    last_check = -1
    eps = eps0
    stable = 0
    ran = episodes
    m = 1
    for e in range(episodes):
        s = start
        g = 0.0
        traj[0] = s
        m = 1
        # the trajectory is kept only if this episode is stored, or may be the last one (learning
        # stops only after a check, or at the cap)
        rec = n_keep > 0 and (e % stride == 0 or e == episodes - 1 or (check_every > 0 and (e + 1) % check_every == 0))
        explore = np.uint64(math.ceil(eps * 9007199254740992.0))  # u < eps  <=>  k < explore (_bits)
        for _t in range(max_steps):
            # epsilon-greedy action, ties broken uniformly at random
            state, draw = _bits(state)
            byte = code[s]
            if draw < explore:
                state, draw = _bits(state)
                a = np.int64(draw >> np.uint64(50))  # int(u * 8)
            elif byte < 8:
                a = np.int64(byte)
            else:  # the rare row with equal values: scan it again, drawing as the tie-break says
                best = q[s, 0]
                a = np.int64(0)
                ties = 1
                for b in range(1, 8):
                    v = q[s, b]
                    if v > best:
                        best = v
                        a = np.int64(b)
                        ties = 1
                    elif v == best:
                        ties += 1
                        state, u = _rand(state)
                        if u * ties < 1.0:
                            a = np.int64(b)
            t = step[s * 8 + a]
            col = t == s  # collision: stay, pay
            done = t == goal and not col
            r = r_col if col else enter[t]  # enter[goal] = r_goal
            boot = 0.0 if done else vmax[t]  # no bootstrap from the terminal sub-goal: r + gamma * 0 = r
            target = r + gamma * boot
            # Eq 15, q[s, a] += alpha * (target - q[s, a]), and the row's summary (update_row)
            mq, best_a, has_tie = update_row(q, s, a, alpha, target)
            vmax[s] = mq
            code[s] = np.uint8(best_a + (8 if has_tie else 0))
            g += r
            s = t
            if rec:
                traj[m] = s
            m += 1
            if done:
                break
        returns[e] = g
        lengths[e] = m - 1
        if n_keep > 0 and e % stride == 0:
            if n_tr == n_keep:  # thin: keep every other, double the stride
                n_tr = _thin(tr_ids, tr_len, tr_ep, n_tr)
                stride *= 2
            if e % stride == 0 and n_tr < n_keep:
                _store(tr_ids, tr_len, tr_ep, n_tr, e, traj, m)
                n_tr += 1
        eps = eps * eps_decay
        if eps < eps_min:
            eps = eps_min
        if check_every > 0 and (e + 1) % check_every == 0:
            m_r, status = _greedy(code, step, start, goal, g_seen, g_cur)
            route = g_cur[:m_r]
            c = (e + 1) // check_every - 1
            if n_gkeep > 0:
                last_check = e
                if c % g_stride == 0:
                    if n_g == n_gkeep:  # thin: keep every other, double the stride
                        n_g = _thin(g_ids, g_len, g_ep, n_g)
                        g_stride *= 2
                    if c % g_stride == 0 and n_g < n_gkeep:
                        _store(g_ids, g_len, g_ep, n_g, e, route, route.shape[0])
                        n_g += 1
            same = status == 0 and m_r == prev_len
            if same:
                for i in range(m_r):
                    if g_cur[i] != g_prev[i]:
                        same = False
                        break
            if same:
                stable += 1
            else:
                stable = 1 if status == 0 else 0
            g_cur, g_prev, prev_len = g_prev, g_cur, m_r  # this route is the next check's previous one
            if stable >= patience:
                ran = e + 1
                break
    last = ran - 1
    if n_keep > 0 and (n_tr == 0 or tr_ep[n_tr - 1] != last):
        k = n_tr if n_tr < n_keep else n_keep - 1
        _store(tr_ids, tr_len, tr_ep, k, last, traj, m)
        n_tr = k + 1
    if n_gkeep > 0 and last_check >= 0 and (n_g == 0 or g_ep[n_g - 1] != last_check):
        k = n_g if n_g < n_gkeep else n_gkeep - 1
        _store(g_ids, g_len, g_ep, k, last_check, g_prev, prev_len)  # the last check's route
        n_g = k + 1
    return (q, returns[:ran], lengths[:ran], _cells(tr_ids, tr_len, n_tr, width, x0, y0), tr_len[:n_tr],
            tr_ep[:n_tr], n_tr, ran, _cells(g_ids, g_len, n_g, width, x0, y0), g_len[:n_g], g_ep[:n_g],
            vmax, code)


@njit(cache=True, nogil=True)
def solve(blocked, clear, sx, sy, gx, gy, x0, y0, step_cost, distance_weight, clearance_weight,
          clearance_target, gamma, reward_goal, reward_collision, alpha, epsilon, epsilon_decay,
          epsilon_min, episodes, max_steps, seed, check_every, patience, heuristic_init,
          trace_max_episodes, trace_max_points, trace_max_greedy, required, dx, dy, ring_dx, ring_dy):
    """One segment, start to finish, in one compiled call (Eq 13-15, the greedy rollout, the trace).

    ``blocked``/``clear`` are the window, ``(sx, sy)``/``(gx, gy)`` the sub-start and sub-goal in
    window cells, ``(x0, y0)`` the window's lower-left cell on the map; the rest are the fields of
    :class:`~core.safety.qlearning.QLearningParams` of the same names (``clearance_weight`` already
    scaled for the round, ``heuristic_init`` = ``q_init == "heuristic"``, ``max_steps`` resolved,
    ``seed`` mixed with the segment), then the move tables (:func:`transitions`). Called with
    keywords. Releases the GIL, so threads can run segments side by side.
    A first element False (sub-goal unreachable in the window) means nothing else was computed.
    """
    h, w = blocked.shape
    s0, s1 = sy * w + sx, gy * w + gx
    nxt, rew = transitions(blocked, clear, gx, gy, step_cost, distance_weight, clearance_weight, clearance_target,
                           required, dx, dy, ring_dx, ring_dy)
    if not _reachable(nxt, s0, s1):
        e32 = np.zeros(0, np.int32)
        return (False, np.zeros((0, 0), np.int8), np.zeros((0, 0), np.float32), np.zeros(0, np.float32),
                e32, np.zeros((0, 0, 2), np.int32), e32, e32, np.zeros((0, 2), np.int64), 0,
                np.zeros((0, 0, 2), np.int32), e32, e32, np.inf)
    if heuristic_init:
        q = _init_q(nxt, rew, s1, w, gamma, step_cost, distance_weight, reward_goal, reward_collision)
    else:
        q = np.zeros((h * w, 8), np.float64)
    step, enter = _learning_tables(nxt, rew, s1, reward_goal)
    q, returns, lengths, tr_pts, tr_len, tr_ep, _n, _ran, g_pts, g_len, g_ep, vmax, code = _learn(
        step, enter, s0, s1, episodes, max_steps, alpha, gamma, epsilon, epsilon_decay, epsilon_min,
        reward_goal, reward_collision, seed, trace_max_episodes, trace_max_points, w, x0, y0,
        check_every, patience, q, trace_max_greedy,
    )
    # the greedy route and policy from the learner's per-state summary (first best action, maximum)
    states = np.empty(h * w + 1, np.int32)
    m, status = _greedy(code, step, s0, s1, np.zeros(h * w, np.bool_), states)
    route = np.empty((m, 2), np.int64)  # grid cells [x, y]
    for i in range(m):
        route[i, 0] = states[i] % w + x0
        route[i, 1] = states[i] // w + y0
    new_min = np.inf  # the route's min clearance strictly between its end points (the acceptance rule)
    for i in range(1, m - 1):
        c = clear[states[i] // w, states[i] % w]
        if c < new_min:
            new_min = c
    policy = np.full((h, w), -1, np.int8)
    max_q = np.full((h, w), np.nan, np.float32)
    for y in range(h):
        for x in range(w):
            if blocked[y, x]:
                continue
            s = y * w + x
            policy[y, x] = code[s] & 7
            max_q[y, x] = vmax[s]
    return (True, policy, max_q, returns.astype(np.float32), lengths, tr_pts, tr_len, tr_ep, route, status, g_pts,
            g_len, g_ep, new_min)


@njit(cache=True)
def kept_nodes(key):
    """Indices of the nodes :func:`~core.safety.qlearning.remove_loops` keeps, for one int key per
    cell: walk the path, and at a cell already on the kept route cut the route back to its first
    visit."""
    pos = Dict.empty(types.int64, types.int64)  # key -> its index in the kept route
    out = np.empty(len(key), np.int64)
    m = 0
    for i in range(len(key)):
        k = key[i]
        j = pos.get(k, -1)
        if j >= 0:
            for d in range(j + 1, m):
                pos.pop(key[out[d]])
            m = j + 1
            continue
        pos[k] = m
        out[m] = i
        m += 1
    return out[:m]
