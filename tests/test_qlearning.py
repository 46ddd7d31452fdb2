"""Q-learning re-planning (Eq 11-15): determinism, legality, clearance never lost, the reasons an
old segment stays, bounded traces, and parameter validation."""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from spraypath.core import GridMap
from spraypath.core.planners import plan
from spraypath.core.safety import (
    ACTIONS,
    QLearningParams,
    find_unsafe_segments,
    repair_path,
    replan_segment,
)
from spraypath.core.planners.neighbourhoods import is_legal_move
from spraypath.core.safety.qlearning import _solve, _transitions, remove_loops


def legal_steps(g: GridMap, cells) -> np.ndarray:
    """Per step of a cell path: one king move that the planners' rule allows (no corner cutting)."""
    p = np.asarray(cells, np.int64).reshape(-1, 2)
    return np.array([max(abs(b[0] - a[0]), abs(b[1] - a[1])) == 1 and is_legal_move(g, a, b)
                     for a, b in zip(p[:-1].tolist(), p[1:].tolist())], bool)


def _grid(w: int, h: int, obstacles) -> GridMap:
    occ = np.zeros((h, w), bool)
    for x, y in obstacles:
        occ[y, x] = True
    return GridMap(occ)


def _wall_case():
    """A path hugging a wall (clearance 1) in open space: Fig 12's situation."""
    g = _grid(30, 20, [(x, 10) for x in range(5, 26)])
    path = np.array([[x, 9] for x in range(30)])
    return g, path


def _clear(g: GridMap, cells: np.ndarray) -> np.ndarray:
    return g.clearance_cells[cells[:, 1], cells[:, 0]]


# ------------------------------------------------------------------ learning does its job


def test_wall_hugging_segment_moves_away_from_the_wall():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    rep = replan_segment(g, path, seg)
    assert rep.accepted, rep.reason
    assert rep.reason == ""
    new = rep.new_cells
    assert tuple(new[0]) == seg.sub_start and tuple(new[-1]) == seg.sub_goal
    assert legal_steps(g, new).all()
    assert rep.old_min_clearance_cells == pytest.approx(1.0)
    assert rep.new_min_clearance_cells > rep.old_min_clearance_cells  # it really gains clearance
    assert rep.new_min_clearance_cells == pytest.approx(_clear(g, new[1:-1]).min())
    x0, y0, x1, y1 = rep.trace.window
    assert (new[:, 0] >= x0).all() and (new[:, 0] <= x1).all() and (new[:, 1] >= y0).all() and (new[:, 1] <= y1).all()
    assert rep.cells is rep.new_cells


def test_clearance_term_is_what_avoids_a_tight_gap():
    # Old route detours at clearance >= 2 around a one-cell gap; straight through the gap is as
    # short but passes at clearance 1. Eq 14 alone (clearance_weight 0) takes the gap and the repair
    # is refused; with the clearance term the learned route keeps its distance.
    g = _grid(11, 12, [(5, 4), (5, 6)])
    path = np.array([(0, 5), (1, 6), (2, 7), (3, 8), (4, 8), (5, 8), (6, 8), (7, 8), (8, 7), (9, 6), (10, 5)])
    (seg,) = find_unsafe_segments(g, path, threshold_cells=100.0)
    plain = replan_segment(g, path, seg, params=QLearningParams(clearance_weight=0.0))
    assert not plain.accepted
    assert plain.reason == "new segment's min clearance 1.00 < old 2.00"
    assert plain.cells is plain.old_cells
    assert plain.new_min_clearance_cells < plain.old_min_clearance_cells
    kept = replan_segment(g, path, seg)
    assert kept.accepted and kept.new_min_clearance_cells >= kept.old_min_clearance_cells


def test_no_collision_free_route_in_the_window_keeps_the_segment():
    # A diagonal wall x + y = 19 across the whole map; the hand-built path crosses it by cutting the
    # corner between two wall cells, which no legal move can do.
    g = _grid(20, 20, [(x, 19 - x) for x in range(20)])
    path = np.array([[i, i] for i in range(20)])
    segs = find_unsafe_segments(g, path)
    (seg,) = [s for s in segs if s.first_index <= 9 <= s.last_index]
    rep = replan_segment(g, path, seg)
    assert not rep.accepted
    assert rep.reason == "no collision-free route in the window"
    assert np.array_equal(rep.cells, path[seg.sub_start_index : seg.sub_goal_index + 1])
    assert len(rep.new_cells) == 0 and math.isnan(rep.new_min_clearance_cells)
    out = repair_path(g, path)
    assert not any(r.accepted for r in out.repairs if r.segment.first_index == seg.first_index)
    assert np.array_equal(out.path_cells[out.path_cells[:, 0] + out.path_cells[:, 1] == 20][:1], [[10, 10]])


def test_failed_greedy_rollout_keeps_the_segment_with_a_reason():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    p = QLearningParams(q_init="zero", episodes=1, check_every=0)
    rep = replan_segment(g, path, seg, params=p)
    assert not rep.accepted
    assert rep.reason.startswith("greedy rollout did not reach the sub-goal")
    assert rep.cells is rep.old_cells
    assert len(rep.trace.returns) == 1


def test_window_too_large_keeps_the_segment():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    rep = replan_segment(g, path, seg, params=QLearningParams(max_window_cells=50))
    assert not rep.accepted and rep.reason.startswith("window of ") and "max_window_cells=50" in rep.reason


def test_segment_of_only_the_fixed_start_is_left_alone():
    path = np.array([[x, 5] for x in range(20)])
    g = _grid(20, 11, [(0, 7)])  # only the start (0, 5) is within 2 of (0, 7)
    (seg,) = find_unsafe_segments(g, path)
    assert seg.touches_start and seg.sub_goal_index == 1
    rep = replan_segment(g, path, seg)
    assert not rep.accepted and rep.reason.startswith("nothing to re-plan")


def test_segment_touching_start_keeps_the_start():
    g = _grid(30, 20, [(x, 10) for x in range(0, 20)])
    path = np.array([[x, 9] for x in range(30)])
    (seg,) = find_unsafe_segments(g, path)
    assert seg.touches_start
    rep = replan_segment(g, path, seg)
    assert rep.accepted, rep.reason
    assert tuple(rep.new_cells[0]) == (0, 9)
    out = repair_path(g, path)
    assert tuple(out.path_cells[0]) == (0, 9) and tuple(out.path_cells[-1]) == (29, 9)


# ------------------------------------------------------------------ determinism and traces


def test_same_seed_same_trace_and_path_different_seed_differs():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    a = replan_segment(g, path, seg, params=QLearningParams(seed=7))
    b = replan_segment(g, path, seg, params=QLearningParams(seed=7))
    c = replan_segment(g, path, seg, params=QLearningParams(seed=8))
    assert np.array_equal(a.new_cells, b.new_cells)
    for name in ("returns", "episode_lengths", "episodes", "points", "lengths", "policy"):
        assert np.array_equal(getattr(a.trace, name), getattr(b.trace, name)), name
    assert np.array_equal(a.trace.max_q, b.trace.max_q, equal_nan=True)
    assert not np.array_equal(a.trace.returns[:50], c.trace.returns[:50])


def test_trace_is_bounded_and_consistent():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    p = QLearningParams(trace_max_episodes=10, trace_max_points=5, check_every=0, episodes=137)
    tr = replan_segment(g, path, seg, params=p).trace
    assert len(tr.returns) == len(tr.episode_lengths) == 137
    assert 2 <= len(tr.episodes) <= 10
    assert tr.episodes[0] == 0 and tr.episodes[-1] == 136
    assert np.all(np.diff(tr.episodes) > 0)
    assert np.all(tr.lengths <= 5) and np.all(tr.lengths >= 2)
    assert tr.points.shape == (len(tr.episodes), tr.lengths.max(), 2)  # padded to the longest kept
    for pts, n in [(tr.points, tr.lengths), (tr.greedy_points, tr.greedy_lengths)]:
        assert not any(pts[i, k:].any() for i, k in enumerate(n.tolist()))  # zeros past each length
    x0, y0, x1, y1 = tr.window
    h, w = y1 - y0 + 1, x1 - x0 + 1
    assert tr.policy.shape == (h, w) and tr.max_q.shape == (h, w)
    blocked = g.occupancy[y0 : y1 + 1, x0 : x1 + 1]
    assert np.all(tr.policy[blocked] == -1) and np.all(tr.policy[~blocked] >= 0)
    assert np.isnan(tr.max_q[blocked]).all() and np.isfinite(tr.max_q[~blocked]).all()
    for i in range(len(tr.episodes)):
        t = tr.trajectory(i)
        assert tuple(t[0]) == seg.sub_start  # each episode starts at the sub-start
        assert (t[:, 0] >= x0).all() and (t[:, 0] <= x1).all() and (t[:, 1] >= y0).all() and (t[:, 1] <= y1).all()
        assert not g.occupancy[t[:, 1], t[:, 0]].any()
    full = replan_segment(g, path, seg, params=replace(p, trace_max_points=1000)).trace
    # Unsubsampled, a kept trajectory has one point per step (plus the start).
    for i, e in enumerate(full.episodes):
        assert full.lengths[i] == min(full.episode_lengths[e] + 1, 1000)


def test_early_stop_runs_fewer_episodes_and_trace_ends_at_the_last():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    rep = replan_segment(g, path, seg, params=QLearningParams(episodes=5000, check_every=50, patience=3))
    n = len(rep.trace.returns)
    assert n < 5000 and n % 50 == 0
    assert rep.trace.episodes[-1] == n - 1


def test_eq14_exactly_without_the_clearance_term():
    g, _ = _wall_case()
    blocked = np.ascontiguousarray(g.occupancy)
    clear = np.ascontiguousarray(g.clearance_cells)
    gx, gy = 20, 3
    nxt, rew = _transitions(blocked, clear, gx, gy, 1.0, 0.2, 0.0, 3.0)
    w = g.width
    for s, a in [(3 * w + 3, 0), (9 * w + 12, 3), (5 * w + 6, 7)]:
        t = nxt[s, a]
        assert t == (s // w + ACTIONS[a, 1]) * w + s % w + ACTIONS[a, 0]
        d = math.hypot(t % w - gx, t // w - gy)
        assert rew[s, a] == pytest.approx(-1.0 - 0.2 * d)  # -1 - lambda * d_goal (sign: see paper-notes)
    assert nxt[9 * w + 10, 0] == -1  # Up from (10, 9) hits the wall at (10, 10)
    assert nxt[9 * w + 4, 5] == -1  # Up-Right from (4, 9) cuts the wall's corner (5, 10)
    _, rew_c = _transitions(blocked, clear, gx, gy, 1.0, 0.2, 2.0, 3.0)
    s, a = 9 * w + 12, 3  # into (13, 9): clearance 1, 2 short of the target 3
    assert rew_c[s, a] == pytest.approx(rew[s, a] - 2.0 * 2.0)


# ------------------------------------------------------------------ repaired paths: legal, never lose clearance


def _check_repair(g: GridMap, path: np.ndarray, out) -> None:
    new = out.path_cells
    assert tuple(new[0]) == tuple(path[0]) and tuple(new[-1]) == tuple(path[-1])
    assert not g.occupancy[new[:, 1], new[:, 0]].any()
    old_steps = {(tuple(a), tuple(b)) for a, b in zip(path[:-1].tolist(), path[1:].tolist())}
    ok = legal_steps(g, new)
    for i, (a, b) in enumerate(zip(new[:-1].tolist(), new[1:].tolist())):
        assert ok[i] or (tuple(a), tuple(b)) in old_steps, (a, b)
    assert _clear(g, new).min() >= _clear(g, path).min() - 1e-12
    assert len({tuple(c) for c in new.tolist()}) == len(new)  # no loops
    for r in out.repairs:
        if r.accepted:
            assert r.new_min_clearance_cells >= r.old_min_clearance_cells - 1e-12
            assert legal_steps(g, r.new_cells).all()
        else:
            assert r.reason


def test_repair_on_paper_like_map_is_legal_and_keeps_clearance(paper_map):
    g, start, goal = paper_map
    res = plan(g, start, goal, planner="traditional")
    out = repair_path(g, res.path_cells)
    _check_repair(g, res.path_cells, out)
    assert out.n_accepted >= 1
    after = find_unsafe_segments(g, out.path_cells)
    assert sum(s.n_unsafe for s in after) < sum(s.n_unsafe for s in out.segments)


def test_repair_of_adaptive_astar_path_is_legal(paper_map):
    g, start, goal = paper_map
    res = plan(g, start, goal, planner="adaptive")
    _check_repair(g, res.path_cells, repair_path(g, res.path_cells))


@pytest.fixture(scope="module")
def paper_map():
    from spraypath.core import random_map

    g = random_map(50, 0.1, seed=3)
    return g, (3, 3), (48, 45)


def test_trace_keeps_bounded_greedy_routes_of_the_checks():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    p = QLearningParams(episodes=300, check_every=5, patience=1000, trace_max_greedy=7)
    rep = replan_segment(g, path, seg, params=p)
    tr = rep.trace
    ep = tr.greedy_episodes
    assert 1 <= len(ep) <= 7 and (np.diff(ep) > 0).all() and ((ep + 1) % 5 == 0).all()
    assert int(ep[-1]) == 299  # the last check is always kept
    assert np.array_equal(tr.greedy_route(len(ep) - 1), rep.new_cells)  # no learning after it
    for i in range(len(ep)):
        r = tr.greedy_route(i)
        assert tuple(r[0]) == seg.sub_start and len(r) <= p.trace_max_points
    assert tr.greedy_index_at(int(ep[0]) - 1) == -1 and tr.greedy_index_at(int(ep[1])) == 1
    none = replan_segment(g, path, seg, params=replace(p, trace_max_greedy=0)).trace
    assert len(none.greedy_episodes) == 0 and none.greedy_points.shape[0] == 0


# ------------------------------------------------------------------ repair rounds (ours)


def _n_threshold_nodes(g: GridMap, cells: np.ndarray) -> int:
    return int(sum(s.n_unsafe for s in find_unsafe_segments(g, cells)))


def _safe_route_exists(g: GridMap, start, goal, thr: float = 2.0) -> bool:
    """Oracle: an 8-connected route (no corner cutting) over cells with clearance > thr (scipy)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    ok = (~g.occupancy) & (g.clearance_cells > thr)
    h, w = ok.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols = [], []
    for dx, dy in ACTIONS.tolist():
        ys, xs = np.nonzero(ok)
        nx, ny = xs + dx, ys + dy
        inb = (nx >= 0) & (ny >= 0) & (nx < w) & (ny < h)
        xs, ys, nx, ny = xs[inb], ys[inb], nx[inb], ny[inb]
        keep = ok[ny, nx]
        if dx and dy:
            keep &= ~g.occupancy[ys, nx] & ~g.occupancy[ny, xs]
        rows.append(idx[ys[keep], xs[keep]])
        cols.append(idx[ny[keep], nx[keep]])
    r, c = np.concatenate(rows), np.concatenate(cols)
    _, lab = connected_components(coo_matrix((np.ones(len(r)), (r, c)), shape=(h * w, h * w)), directed=False)
    return bool(lab[idx[start[1], start[0]]] == lab[idx[goal[1], goal[0]]])


@pytest.fixture(scope="module")
def tunnel7():
    from spraypath.core import load_map

    g = load_map("tunnel:7")
    res = plan(g, g.meta["start"], g.meta["goal"], planner="adaptive")
    return g, res.path_cells


def test_repair_rounds_clear_the_default_map(tunnel7):
    # tunnel:7 (the bundled default): the single pass leaves nodes by the wall although a route
    # above the threshold exists (checked by the oracle, from the first to the last node of the
    # path that is above it); the rounds remove every one of them.
    g, path = tunnel7
    c = g.clearance_cells[path[:, 1], path[:, 0]]
    safe = np.nonzero(c > 2.0 + 1e-9)[0]
    assert _safe_route_exists(g, tuple(path[safe[0]]), tuple(path[safe[-1]]))
    one = repair_path(g, path, params=QLearningParams(repair_rounds=1))
    out = repair_path(g, path)
    assert one.rounds == 1 and {r.round for r in one.repairs} == {0}
    assert _n_threshold_nodes(g, one.path_cells) > 0  # what the rounds are for
    assert _n_threshold_nodes(g, out.path_cells) == 0
    assert out.rounds >= 2 and max(r.round for r in out.repairs) == out.rounds - 1
    _check_repair(g, path, out)
    # round 0 of the default is the single pass itself
    n0 = sum(r.round == 0 for r in out.repairs)
    assert [r.to_dict() | {"time_s": 0} for r in out.repairs[:n0]] == [r.to_dict() | {"time_s": 0} for r in one.repairs]


def test_later_rounds_only_take_improvements_and_never_add_threshold_nodes(paper_map):
    g, start, goal = paper_map
    for planner in ("adaptive", "traditional"):
        path = plan(g, start, goal, planner=planner).path_cells
        one = repair_path(g, path, params=QLearningParams(repair_rounds=1))
        out = repair_path(g, path)
        _check_repair(g, path, out)
        assert _n_threshold_nodes(g, out.path_cells) <= _n_threshold_nodes(g, one.path_cells) <= _n_threshold_nodes(g, path)
        assert _clear(g, out.path_cells).min() >= _clear(g, one.path_cells).min() - 1e-12
        for r in out.repairs:
            if r.round > 0 and r.accepted:
                n_old = _n_threshold_nodes(g, r.old_cells[1:-1]) if len(r.old_cells) > 2 else 0
                n_new = _n_threshold_nodes(g, r.new_cells[1:-1]) if len(r.new_cells) > 2 else 0
                assert r.new_min_clearance_cells > r.old_min_clearance_cells or n_new < n_old
            if r.round > 0:
                x0, y0, x1, y1 = r.trace.window
                s = r.segment
                if x1 >= x0:  # the window grows with the round (unless clipped by the map)
                    m = 3 * (r.round + 1)
                    assert x0 == max(0, int(r.old_cells[:, 0].min()) - m)
                    assert y1 == min(g.height - 1, int(r.old_cells[:, 1].max()) + m)
                assert tuple(r.old_cells[0]) == s.sub_start and tuple(r.old_cells[-1]) == s.sub_goal


def test_repair_rounds_are_deterministic_under_the_seed(tunnel7):
    g, path = tunnel7
    a, b = repair_path(g, path, params=QLearningParams(seed=5)), repair_path(g, path, params=QLearningParams(seed=5))
    assert np.array_equal(a.path_cells, b.path_cells) and a.rounds == b.rounds
    assert [(r.round, r.accepted, r.reason, r.new_cells.tolist()) for r in a.repairs] == [
        (r.round, r.accepted, r.reason, r.new_cells.tolist()) for r in b.repairs]
    for ra, rb in zip(a.repairs, b.repairs):
        assert np.array_equal(ra.trace.returns, rb.trace.returns)


def test_rounds_with_eq14_exactly_keep_the_clearance_weight_zero(tunnel7):
    # clearance_weight 0 (Eq 14 exactly) stays 0 in every round: the result never depends on growth
    g, path = tunnel7
    a = repair_path(g, path, params=QLearningParams(clearance_weight=0.0))
    b = repair_path(g, path, params=QLearningParams(clearance_weight=0.0, round_clearance_growth=50.0))
    assert np.array_equal(a.path_cells, b.path_cells)
    _check_repair(g, path, a)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 100_000), density=st.floats(0.05, 0.3), size=st.integers(12, 32))
def test_repair_property_on_random_maps(seed, density, size):
    rng = np.random.default_rng(seed)
    occ = rng.random((size, size)) < density
    lab, n = ndimage.label(~occ)
    if n == 0:
        return
    big = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    ys, xs = np.nonzero(lab == big)
    if len(xs) < 2:
        return
    i, j = rng.choice(len(xs), size=2, replace=False)
    g = GridMap(occ)
    res = plan(g, (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j])), planner="traditional")
    if not res.success:
        return
    params = QLearningParams(seed=int(rng.integers(0, 1000)), window_margin_cells=int(rng.integers(0, 5)))
    _check_repair(g, res.path_cells, repair_path(g, res.path_cells, params=params))


# ------------------------------------------------------------------ helpers


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_transitions_allow_exactly_the_planners_legal_moves(seed):
    # The agent's moves (Eq 13) come from the planners' one rule: every (cell, action) of a random
    # window is a move iff neighbourhoods.is_legal_move allows it, the window's edge as the map's.
    occ = np.random.default_rng(seed).random((9, 11)) < 0.3
    g = GridMap(occ)
    nxt, _ = _transitions(np.ascontiguousarray(occ), np.ones(occ.shape), 0, 0, 1.0, 0.2, 0.0, 3.0)
    h, w = occ.shape
    n_moves = 0
    for y in range(h):
        for x in range(w):
            for a, (dx, dy) in enumerate(ACTIONS.tolist()):
                legal = not occ[y, x] and is_legal_move(g, (x, y), (x + dx, y + dy))
                assert (nxt[y * w + x, a] >= 0) == legal, ((x, y), (dx, dy))
                if legal:
                    n_moves += 1
                    assert nxt[y * w + x, a] == (y + dy) * w + x + dx
    assert n_moves > 0
    # the step helper of these tests: (2,1)->(3,2) cuts between (3,1) and (2,2); (4,2)->(4,4) jumps;
    # (3,3)->(2,2) enters an obstacle.
    g = _grid(5, 5, [(2, 2), (3, 1)])
    path = np.array([[0, 0], [1, 1], [2, 1], [3, 2], [4, 2], [4, 4], [3, 3], [2, 2]])
    assert legal_steps(g, path).tolist() == [True, True, False, True, False, True, False]


def test_remove_loops_cuts_revisits():
    p = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 0], [1, 1], [2, 1], [3, 1]])
    assert remove_loops(p).tolist() == [[0, 0], [1, 0], [1, 1], [2, 1], [3, 1]]
    assert remove_loops(np.array([[0, 0], [1, 1]])).tolist() == [[0, 0], [1, 1]]


def _remove_loops_plain(p: np.ndarray) -> list[list[int]]:
    """remove_loops' rule in plain Python: a revisited cell cuts the route back to its first visit."""
    out: list[tuple[int, int]] = []
    where: dict[tuple[int, int], int] = {}
    for x, y in p.tolist():
        j = where.get((x, y))
        if j is not None:
            for dropped in out[j + 1 :]:
                del where[dropped]
            del out[j + 1 :]
            continue
        where[(x, y)] = len(out)
        out.append((x, y))
    return [list(c) for c in out]


@settings(deadline=None, max_examples=200)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 80))
def test_remove_loops_equals_the_plain_rule(seed, n):
    """The compiled walk (remove_loops) on random king-move walks, which cross themselves often."""
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.integers(-1, 2, size=(n, 2)), axis=0) + rng.integers(0, 3, size=2)
    got = remove_loops(p)
    assert got.dtype == np.int64 and got.shape == (len(got), 2)
    assert got.tolist() == _remove_loops_plain(p)


def test_replan_rejects_a_foreign_segment_and_bad_params():
    g, path = _wall_case()
    (seg,) = find_unsafe_segments(g, path)
    with pytest.raises(ValueError, match="does not belong"):
        replan_segment(g, path[::-1], seg)
    with pytest.raises(ValueError, match="QLearningParams"):
        replan_segment(g, path, seg, params={"alpha": 0.1})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="UnsafeSegment"):
        replan_segment(g, path, (1, 2))  # type: ignore[arg-type]


# ------------------------------------------------------------------ parameter validation


@pytest.mark.parametrize(
    "field, bad",
    [
        ("alpha", 0.0), ("alpha", 1.5), ("alpha", math.nan), ("alpha", -0.1),
        ("gamma", 1.0), ("gamma", -0.1), ("gamma", math.nan),
        ("epsilon", 1.1), ("epsilon", -0.01), ("epsilon", math.inf),
        ("epsilon_decay", 0.0), ("epsilon_decay", 1.01),
        ("epsilon_min", 0.5), ("epsilon_min", -1.0),
        ("reward_goal", 0.0), ("reward_goal", -100.0), ("reward_goal", math.nan),
        ("reward_collision", 0.0), ("reward_collision", 50.0),
        ("step_cost", -1.0), ("distance_weight", -0.2), ("distance_weight", math.nan),
        ("clearance_weight", -1.0), ("clearance_weight", math.inf), ("clearance_target_cells", 0.0),
        ("episodes", 0), ("episodes", 2.5), ("episodes", -3), ("episodes", math.nan),
        ("check_every", -1), ("patience", 0),
        ("max_steps_per_episode", 0), ("max_steps_per_episode", 1.5),
        ("window_margin_cells", -1), ("window_margin_cells", 0.5), ("max_window_cells", 0),
        ("seed", -1), ("seed", 1.5), ("seed", True),
        ("trace_max_episodes", -1), ("trace_max_points", 1),
        ("q_init", "random"), ("alpha", "0.1"),
        ("repair_rounds", 0), ("repair_rounds", 21), ("repair_rounds", 1.5),
        ("round_clearance_growth", 0.5), ("round_clearance_growth", math.nan),
        ("trace_max_greedy", -1), ("trace_max_greedy", 10_001),
    ],
)
def test_bad_params_raise_naming_the_field(field, bad):
    with pytest.raises(ValueError, match=field):
        QLearningParams(**{field: bad})


def test_default_params_are_the_papers():
    p = QLearningParams()
    assert (p.alpha, p.gamma, p.epsilon) == (0.1, 0.9, 0.2)  # Sec 3.1
    assert (p.reward_goal, p.reward_collision, p.step_cost, p.distance_weight) == (100.0, -50.0, 1.0, 0.2)  # Eq 14
    assert p.epsilon_decay == 1.0


# ------------------------------------------------------------------ parallel repair: same result for any number of workers


_TRACE_FIELDS = ("returns", "episode_lengths", "episodes", "points", "lengths", "policy", "max_q",
                 "greedy_episodes", "greedy_points", "greedy_lengths")


def _same_repair(a, b) -> None:
    """Bit for bit, every field but the wall time."""
    assert (a.segment.to_dict(), a.accepted, a.reason, a.round, a.trace.window) == (
        b.segment.to_dict(), b.accepted, b.reason, b.round, b.trace.window)
    assert np.array_equal(a.old_cells, b.old_cells) and np.array_equal(a.new_cells, b.new_cells)
    assert np.array_equal([a.old_min_clearance_cells, a.new_min_clearance_cells],
                          [b.old_min_clearance_cells, b.new_min_clearance_cells], equal_nan=True)
    for name in _TRACE_FIELDS:
        x, y = getattr(a.trace, name), getattr(b.trace, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name


@pytest.mark.parametrize("map_seed, q_seed", [(1, 0), (2, 7), (3, 123), (4, 99)])
def test_parallel_repair_equals_serial_bit_for_bit(map_seed, q_seed):
    from spraypath.core import random_map

    g = random_map(80, 0.12, seed=map_seed, keep_free=[(2, 2), (77, 77)])
    res = plan(g, (2, 2), (77, 77), planner="adaptive")
    assert res.success
    params = QLearningParams(seed=q_seed)
    serial = repair_path(g, res.path_cells, params=params, workers=1)
    assert len(serial.repairs) >= 4 and serial.rounds >= 2  # enough segments for the threads to share
    for workers in (2, 3, 8):
        par = repair_path(g, res.path_cells, params=params, workers=workers)
        assert np.array_equal(par.path_cells, serial.path_cells)
        assert (par.rounds, par.loops_removed) == (serial.rounds, serial.loops_removed)
        assert [x.to_dict() for x in par.segments] == [x.to_dict() for x in serial.segments]
        assert len(par.repairs) == len(serial.repairs)
        for a, b in zip(par.repairs, serial.repairs):
            _same_repair(a, b)
    # Each segment's stream depends on the seed, its index and the round only, not on what ran
    # before it: round 0 re-planned alone, last segment first, gives the same repairs.
    first = [r for r in serial.repairs if r.round == 0]
    for r in reversed(first):
        _same_repair(replan_segment(g, res.path_cells, r.segment, params=params), r)


def test_parallel_pipeline_equals_serial(tunnel7):
    from spraypath.core import load_map
    from spraypath.core.safety import run_pipeline

    g = load_map("tunnel:7")
    a = run_pipeline(g, g.meta["start"], g.meta["goal"], workers=1)
    b = run_pipeline(g, g.meta["start"], g.meta["goal"], workers=2)
    assert np.array_equal(a.final_path_cells, b.final_path_cells)
    assert np.array_equal(a.smoothed_m, b.smoothed_m)
    for x, y in zip(a.repair.repairs, b.repair.repairs, strict=True):
        _same_repair(x, y)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_workers_must_be_a_positive_int(bad):
    g, path = _wall_case()
    with pytest.raises(ValueError, match="workers"):
        repair_path(g, path, workers=bad)


def _repair_in_child(args):
    g, path = args
    return repair_path(g, path, params=QLearningParams(seed=3), workers=2).path_cells


def test_parallel_repair_works_in_a_forked_child(tunnel7):
    # The kept thread pool does not survive a fork (the experiment runner forks worker processes):
    # a child starts its own instead of waiting on threads that are not there.
    import multiprocessing

    g, path = tunnel7
    here = repair_path(g, path, params=QLearningParams(seed=3), workers=2).path_cells  # the pool now exists
    with multiprocessing.get_context("fork").Pool(1) as pool:
        there = pool.apply_async(_repair_in_child, ((g, path),)).get(timeout=120)
    assert np.array_equal(here, there)


def test_pipeline_checks_workers_in_every_mode():
    from spraypath.core import load_map
    from spraypath.core.safety import PipelineParams, run_pipeline

    g = load_map("tunnel:7")
    with pytest.raises(ValueError, match="workers"):
        run_pipeline(g, g.meta["start"], g.meta["goal"], params=PipelineParams(mode="adaptive"), workers=0)


@functools.lru_cache(maxsize=None)
def _row_kernels():
    """(plain, vector): update_row_reference (Eq 15 and the greedy summary element by element, the
    loop that core.safety.qlearning.update_row replaces) compiled as it is, and update_row itself."""
    from numba import njit

    from spraypath.core.safety.qlearning import update_row, update_row_reference

    plain = njit(cache=False)(update_row_reference)

    @njit(cache=False)
    def vec(q, s, a, alpha, target):
        return update_row(q, s, a, alpha, target)

    return plain, vec


@settings(max_examples=300, deadline=None)
@given(vals=st.lists(st.integers(-3, 3), min_size=8, max_size=8), a=st.integers(0, 7),
       target=st.integers(-4, 4), scale=st.sampled_from([1.0, 0.37, 1e3]))
def test_vector_row_update_equals_the_plain_loop(vals, a, target, scale):
    """core.safety.qlearning.update_row (one vector load before the store) gives the plain loop's new
    value, maximum, tie flag and, without a tie, its greedy action; small integer rows make ties."""
    plain, vec = _row_kernels()
    q = np.zeros((3, 8))
    q[1] = np.asarray(vals, float) * scale
    q1, q2 = q.copy(), q.copy()
    want = plain(q1, 1, a, 0.5, target * scale)
    got = vec(q2, 1, a, 0.5, target * scale)
    assert np.array_equal(q1, q2)
    assert got[0] == want[0] and got[2] == want[2]
    if not want[2]:
        assert got[1] == want[1]


def test_update_row_equals_the_eq15_reference_in_python_on_random_rows():
    """update_row against update_row_reference run as plain Python (not compiled) on seeded random
    tables: the same Q-table after the update bit for bit, the same maximum, first best action and
    tie flag; rows drawn from a few values (many ties) and from a continuum, random alpha/target."""
    from spraypath.core.safety.qlearning import update_row_reference

    _, vec = _row_kernels()
    rng = np.random.default_rng(15)
    ties = 0
    for i in range(2000):
        n = int(rng.integers(1, 6))
        q = rng.integers(-2, 3, size=(n, 8)).astype(float) if i % 2 else rng.normal(0.0, 50.0, size=(n, 8))
        s, a = int(rng.integers(0, n)), int(rng.integers(0, 8))
        alpha = float(rng.uniform(0.01, 1.0)) if i % 3 else 1.0
        target = float(rng.normal(0.0, 60.0)) if i % 4 else float(q[s, int(rng.integers(0, 8))])
        want_q, got_q = q.copy(), q.copy()
        want = update_row_reference(want_q, s, a, alpha, target)
        got = vec(got_q, s, a, alpha, target)
        assert np.array_equal(got_q.view(np.int64), want_q.view(np.int64)), (i, q[s], a, alpha, target)
        assert (float(got[0]), int(got[1]), bool(got[2])) == (float(want[0]), int(want[1]), bool(want[2])), i
        ties += bool(want[2])
    assert 200 < ties < 1800  # both kinds of row were drawn


def test_threads_cap_limits_the_default_only():
    from spraypath.core.safety.qlearning import resolve_workers
    from spraypath.core.threads import threads_cap as repair_threads_cap

    every = resolve_workers(None)
    with repair_threads_cap(1):
        assert resolve_workers(None) == 1
        assert resolve_workers(3) == 3  # an explicit count is the caller's choice
        with repair_threads_cap(2):
            assert resolve_workers(None) == min(2, every)
        assert resolve_workers(None) == 1
    assert resolve_workers(None) == every
    with pytest.raises(ValueError, match="n must be an int >= 1"):
        with repair_threads_cap(0):
            pass


def test_integer_draws_equal_the_float_draws():
    """_learn's exploration test and random action on the draw's 53-bit integer ``k`` (``_bits``) are
    _rand's float tests: ``u = k / 2**53``, so ``u < eps`` iff ``k < ceil(eps * 2**53)`` and
    ``int(u * 8) == k >> 50``; checked at the threshold itself, for edge and random eps, and along a
    generator's stream (the same states)."""
    from numba import njit

    from spraypath.core.safety._qkernels import _bits, _rand

    @njit(cache=False)
    def both(x):
        x1, u = _rand(x)
        x2, k = _bits(x)
        return x1, u, x2, k

    two53 = 2.0**53
    rng = np.random.default_rng(53)
    for eps in [0.0, 1.0, 0.2, 0.5, 1e-300, 5e-324, 2.0**-53, 3 * 2.0**-54, 1 - 2.0**-53, *rng.uniform(0, 1, 50)]:
        thr = math.ceil(eps * two53)
        for k in {max(thr - 1, 0), thr, min(thr + 1, 2**53 - 1), 0, 2**53 - 1}:
            assert (k < thr) == (k * (1.0 / 9007199254740992.0) < eps), (eps, k)
    x = np.uint64(0x9E3779B97F4A7C15)
    for _ in range(2000):
        x1, u, x2, k = both(x)
        assert x1 == x2 and 0.0 <= u < 1.0 and float(k) * (1.0 / two53) == u and int(u * 8.0) == int(k) >> 50
        x = np.uint64(x1)  # the kernels' state is a uint64 (a Python int would type as int64)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learning_tables_are_the_transitions(seed):
    """_learning_tables: a legal move's next state, a collision's own state (Eq 13), and per cell the
    reward of entering it (Eq 14: the same for every legal move into it; the goal's reward_goal)."""
    from spraypath.core.safety._qkernels import _learning_tables

    rng = np.random.default_rng(seed)
    occ = rng.random((9, 11)) < 0.25
    occ[4, 5] = False
    clear = rng.uniform(0.5, 4.0, occ.shape)
    nxt, rew = _transitions(np.ascontiguousarray(occ), clear, 5, 4, 1.0, 0.2, 1.5, 3.0)
    goal = 4 * 11 + 5
    step, enter = _learning_tables(nxt, rew, goal, 100.0)
    s = np.repeat(np.arange(nxt.shape[0]), 8).reshape(nxt.shape)
    assert np.array_equal(step.reshape(nxt.shape), np.where(nxt < 0, s, nxt))
    legal = (nxt >= 0) & (nxt != goal)
    assert legal.any() and np.array_equal(enter[nxt[legal]], rew[legal])
    assert enter[goal] == 100.0


def test_learner_equals_the_textbook_loop_on_the_two_tables():
    """The compiled learner (fused tables, integer draws, update_row) against the plain loop it
    replaced, written out here on transitions' (n, 8) tables with the float draws: epsilon-greedy
    with random tie-breaks, a collision stays and pays, no bootstrap from the sub-goal, Eq 15. Same
    generator, so the same episodes: returns, lengths, greedy policy and max Q equal bit for bit."""
    from numba import njit

    from spraypath.core.safety._qkernels import _init_q, _rand, _splitmix64

    @njit(cache=False)
    def textbook(nxt, rew, q, start, goal, episodes, max_steps, alpha, gamma, eps, eps_decay, eps_min,
                 r_goal, r_col, seed):
        state = _splitmix64(np.uint64(seed))
        if state == np.uint64(0):
            state = np.uint64(0x9E3779B97F4A7C15)
        returns = np.zeros(episodes)
        lengths = np.zeros(episodes, np.int32)
        for e in range(episodes):
            s, g, m = start, 0.0, 0
            for _t in range(max_steps):
                state, u = _rand(state)
                if u < eps:
                    state, u = _rand(state)
                    a = min(int(u * 8.0), 7)
                else:
                    best, a, ties = q[s, 0], 0, 1
                    for b in range(1, 8):
                        if q[s, b] > best:
                            best, a, ties = q[s, b], b, 1
                        elif q[s, b] == best:
                            ties += 1
                            state, u = _rand(state)
                            if u * ties < 1.0:
                                a = b
                t, done = nxt[s, a], False
                if t < 0:
                    r, t = r_col, s
                elif t == goal:
                    r, done = r_goal, True
                else:
                    r = rew[s, a]
                target = r if done else r + gamma * q[t].max()
                q[s, a] = q[s, a] + alpha * (target - q[s, a])  # Eq 15
                g += r
                s = t
                m += 1
                if done:
                    break
            returns[e], lengths[e] = g, m
            eps = max(eps * eps_decay, eps_min)
        return returns, lengths

    rng = np.random.default_rng(7)
    checked = 0
    for case in range(6):
        occ = rng.random((12, 14)) < 0.2
        occ[1, 1] = occ[10, 12] = False
        clear = np.ascontiguousarray(rng.integers(1, 5, occ.shape).astype(float))  # whole values: ties
        kw = dict(step_cost=1.0, distance_weight=0.2, clearance_weight=1.0, clearance_target=3.0, gamma=0.9,
                  reward_goal=100.0, reward_collision=-50.0, alpha=0.1, epsilon=0.2 if case % 2 else 0.6,
                  epsilon_decay=1.0 if case < 3 else 0.99, epsilon_min=0.05, episodes=150, max_steps=80,
                  seed=case, check_every=0, patience=1, heuristic_init=case % 3 != 2, trace_max_episodes=0,
                  trace_max_points=2, trace_max_greedy=0)
        out = _solve(np.ascontiguousarray(occ), clear, 1, 1, 12, 10, x0=0, y0=0, **kw)
        if not out[0]:
            continue
        nxt, rew = _transitions(np.ascontiguousarray(occ), clear, 12, 10, 1.0, 0.2, 1.0, 3.0)
        s0, s1 = 1 * 14 + 1, 10 * 14 + 12
        q = (_init_q(nxt, rew, s1, 14, 0.9, 1.0, 0.2, 100.0, -50.0) if kw["heuristic_init"]
             else np.zeros((nxt.shape[0], 8)))
        returns, lengths = textbook(nxt, rew, q, s0, s1, 150, 80, 0.1, 0.9, kw["epsilon"], kw["epsilon_decay"], 0.05,
                                    100.0, -50.0, case)
        assert np.array_equal(out[3], returns.astype(np.float32)) and np.array_equal(out[4], lengths), case
        free = ~occ.ravel()
        best = q.max(axis=1)
        first = np.argmax(q == best[:, None], axis=1)
        assert np.array_equal(out[1].ravel()[free], first[free]), case
        assert np.array_equal(out[2].ravel()[free], best[free].astype(np.float32)), case
        checked += 1
    assert checked >= 4
