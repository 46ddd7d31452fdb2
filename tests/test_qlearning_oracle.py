"""Q-learning (Eq 15) against value iteration on the same MDP: the learned table converges to Q*.

The oracle rebuilds the MDP of core/safety/qlearning.py's module docstring independently of the
code under test: moves from :func:`core.planners.neighbourhoods.is_legal_move` on the window (its
edge as the map's edge), Eq 13 (a collision stays put and pays ``reward_collision``), Eq 14 with our
sign and clearance term (charged on the cell entered), the sub-goal terminal (no bootstrap), and
solves Bellman's optimality equation by value iteration. The learner runs in a deterministic MDP,
so with every (state, action) pair visited often (epsilon = 1: off-policy Q-learning still learns
Q*) its values match Q* to float32 precision, from either initial table.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core import GridMap
from spraypath.core.planners.neighbourhoods import is_legal_move
from spraypath.core.safety import ACTIONS
from spraypath.core.safety.qlearning import _solve

STEP, LAM, W_CLEAR, C_TARGET = 1.0, 0.2, 1.0, 3.0
GAMMA, R_GOAL, R_COL = 0.9, 100.0, -50.0


def _windows():
    """Small windows with obstacles, a sub-start and a sub-goal, and a clearance field."""
    a = np.zeros((5, 7), bool)
    a[1:4, 3] = True  # a wall to go round
    b = np.zeros((6, 6), bool)
    b[2, 0:4] = True
    b[4, 2:6] = True  # a corridor that winds
    c = np.random.default_rng(4).random((5, 6)) < 0.2
    c[0, 0] = c[4, 5] = False
    out = []
    for occ, start, goal in ((a, (0, 2), (6, 2)), (b, (0, 0), (5, 5)), (c, (0, 0), (5, 4))):
        clear = np.random.default_rng(1).uniform(0.5, 4.0, occ.shape)  # any field: the MDP is what counts
        out.append((occ, clear, start, goal))
    return out


def _value_iteration(occ, clear, goal, *, tol=1e-12):
    """Q* of the window's MDP, ``(h*w, 8)``, by value iteration from the definitions (not the kernel)."""
    h, w = occ.shape
    g = GridMap(occ)
    n = h * w
    nxt = np.full((n, 8), -1, np.int64)
    rew = np.zeros((n, 8))
    gx, gy = goal
    for y in range(h):
        for x in range(w):
            s = y * w + x
            for a, (dx, dy) in enumerate(ACTIONS.tolist()):
                if occ[y, x] or not is_legal_move(g, (x, y), (x + dx, y + dy)):
                    nxt[s, a], rew[s, a] = s, R_COL  # Eq 13: a collision stays and pays
                    continue
                tx, ty = x + dx, y + dy
                nxt[s, a] = ty * w + tx
                if (tx, ty) == goal:
                    rew[s, a] = R_GOAL
                else:
                    d = math.hypot(tx - gx, ty - gy)
                    rew[s, a] = -STEP - LAM * d - W_CLEAR * max(0.0, C_TARGET - clear[ty, tx])
    terminal = (nxt == gy * w + gx) & (rew == R_GOAL)
    q = np.zeros((n, 8))
    for _ in range(100_000):
        v = q.max(axis=1)
        new = rew + GAMMA * np.where(terminal, 0.0, v[nxt])
        if np.abs(new - q).max() < tol:
            return new, nxt, rew
        q = new
    raise AssertionError("value iteration did not converge")


def _reachable(nxt, start):
    seen = {start}
    todo = [start]
    while todo:
        s = todo.pop()
        for t in nxt[s].tolist():
            if t not in seen:
                seen.add(t)
                todo.append(t)
    return seen


def _learn(occ, clear, start, goal, *, q_init: str, episodes: int, alpha: float, epsilon: float, seed: int = 0):
    h, w = occ.shape
    out = _solve(np.ascontiguousarray(occ), np.ascontiguousarray(clear), start[0], start[1], goal[0], goal[1],
                 x0=0, y0=0, step_cost=STEP, distance_weight=LAM, clearance_weight=W_CLEAR,
                 clearance_target=C_TARGET, gamma=GAMMA, reward_goal=R_GOAL, reward_collision=R_COL,
                 alpha=alpha, epsilon=epsilon, epsilon_decay=1.0, epsilon_min=0.0, episodes=episodes,
                 max_steps=10 * (w + h), seed=seed, check_every=0, patience=1,
                 heuristic_init=q_init == "heuristic", trace_max_episodes=1, trace_max_points=2,
                 trace_max_greedy=0)
    ok, policy, max_q = out[0], out[1], out[2]
    assert ok
    return policy, max_q


@pytest.mark.parametrize("q_init", ["heuristic", "zero"])
@pytest.mark.parametrize("case", range(3))
def test_learned_values_and_policy_match_value_iteration(case, q_init):
    occ, clear, start, goal = _windows()[case]
    h, w = occ.shape
    q_star, nxt, _ = _value_iteration(occ, clear, goal)
    v_star = q_star.max(axis=1)
    policy, max_q = _learn(occ, clear, start, goal, q_init=q_init, episodes=6000, alpha=0.5, epsilon=1.0)
    cells = sorted(_reachable(nxt, start[1] * w + start[0]) - {goal[1] * w + goal[0]})
    assert len(cells) >= 10
    for s in cells:
        x, y = s % w, s // w
        # max_a Q(s, a) is V*(s) (the table is float32 in the trace)
        assert max_q[y, x] == pytest.approx(v_star[s], abs=1e-3), (x, y)
        # the greedy action is an optimal one (ties: any of them)
        assert q_star[s, policy[y, x]] == pytest.approx(v_star[s], abs=1e-3), (x, y)
    # the values differ enough between cells for a wrong learner to show (e.g. a bootstrap from the
    # terminal sub-goal, or a reward charged on the cell left instead of the one entered)
    assert np.ptp(v_star[cells]) > 20.0


def test_greedy_route_at_the_defaults_is_optimal_from_the_start():
    # The paper's settings (alpha 0.1, epsilon 0.2, heuristic start): the greedy route from the
    # sub-start earns the optimal discounted return V*(start).
    occ, clear, start, goal = _windows()[0]
    h, w = occ.shape
    q_star, nxt, rew = _value_iteration(occ, clear, goal)
    policy, _ = _learn(occ, clear, start, goal, q_init="heuristic", episodes=3000, alpha=0.1, epsilon=0.2)
    s, ret, disc, g = start[1] * w + start[0], 0.0, 1.0, goal[1] * w + goal[0]
    for _ in range(h * w):
        a = int(policy[s // w, s % w])
        ret += disc * rew[s, a]
        disc *= GAMMA
        if nxt[s, a] == g:
            break
        s = int(nxt[s, a])
    else:
        raise AssertionError("greedy route did not reach the sub-goal")
    assert ret == pytest.approx(q_star[start[1] * w + start[0]].max(), abs=1e-6)
