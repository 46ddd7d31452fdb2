"""Q-learning segment repair: our numba kernel against a plain pure-Python tabular Q-learning.

On the paper's 200x200 / 10% maps (seeds 1-10, start (3, 3), goal (195, 195)), adaptive A* plans a
path; of its unsafe segments the median one by window size is "the typical segment". For each map
this times

* ``replan_segment`` with the default parameters (early stop on a stable greedy route), and
* the same learning with early stop off and a fixed number of episodes, next to the peer: a plain
  pure-Python tabular Q-learning (lists, ``random.Random``) of the same MDP (same transitions,
  rewards, initial Q-table, epsilon-greedy, episodes and step cap), which must reach the sub-goal too.

Those are the inner kernel's figures (one segment, the named comparison). Beside them, the
end-to-end figure users see: the front door ``spraypath.plan(Problem(grid, (3, 3), (195, 195),
planner="pipeline", safety=paper, params=PipelineParams(mode="adaptive+q")))`` on the same map, its
wall time (``door ms``) and its Q-learning stage (every unsafe segment of the path, every round:
``door q ms``), median of ``--repeats``.

Run: ``.venv/bin/python benchmarks/bench_qlearning.py [--episodes 500] [--repeats 5]``
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spraypath.core import random_map  # noqa: E402
from spraypath.core.planners import plan  # noqa: E402
from spraypath.core.safety import QLearningParams, find_unsafe_segments, replan_segment  # noqa: E402
from spraypath.core.safety import PipelineParams  # noqa: E402
from spraypath.core.safety.profile import SafetyParams  # noqa: E402
from spraypath.core.api import Problem, plan as front_plan  # noqa: E402

PAPER = SafetyParams(profile="paper")

MOVES = [(0, 1), (0, -1), (-1, 0), (1, 0), (-1, 1), (1, 1), (-1, -1), (1, -1)]


def python_qlearning(grid, path, seg, p: QLearningParams, episodes: int, seed: int):
    """The peer: one segment's repair in plain Python. Returns (greedy route, episodes run)."""
    old = path[seg.sub_start_index : seg.sub_goal_index + 1]
    m = p.window_margin_cells
    x0, y0 = max(0, int(old[:, 0].min()) - m), max(0, int(old[:, 1].min()) - m)
    x1 = min(grid.width - 1, int(old[:, 0].max()) + m)
    y1 = min(grid.height - 1, int(old[:, 1].max()) + m)
    w, h = x1 - x0 + 1, y1 - y0 + 1
    occ = grid.occupancy[y0 : y1 + 1, x0 : x1 + 1].tolist()
    clear = grid.clearance_cells[y0 : y1 + 1, x0 : x1 + 1].tolist()
    gx, gy = seg.sub_goal[0] - x0, seg.sub_goal[1] - y0
    start = (seg.sub_start[1] - y0) * w + seg.sub_start[0] - x0
    goal = gy * w + gx
    n = w * h
    nxt = [[-1] * 8 for _ in range(n)]
    rew = [[0.0] * 8 for _ in range(n)]
    for y in range(h):
        for x in range(w):
            if occ[y][x]:
                continue
            for a, (dx, dy) in enumerate(MOVES):
                nx, ny = x + dx, y + dy
                if not (0 <= nx < w and 0 <= ny < h) or occ[ny][nx]:
                    continue
                if dx and dy and (occ[y][nx] or occ[ny][x]):
                    continue
                nxt[y * w + x][a] = ny * w + nx
                r = -p.step_cost - p.distance_weight * math.hypot(nx - gx, ny - gy)
                r -= p.clearance_weight * max(0.0, p.clearance_target_cells - clear[ny][nx])
                rew[y * w + x][a] = r
    # Same optimistic initial table as the kernel (q_init="heuristic").
    cheb = [max(abs(s % w - gx), abs(s // w - gy)) for s in range(n)]
    v = [0.0] * (max(cheb) + 1)
    if len(v) > 1:
        v[1] = p.reward_goal
    for k in range(2, len(v)):
        v[k] = -p.step_cost - p.distance_weight * (k - 1) + p.gamma * v[k - 1]
    q = [[0.0] * 8 for _ in range(n)]
    for s in range(n):
        for a in range(8):
            t = nxt[s][a]
            q[s][a] = p.reward_collision + p.gamma * v[cheb[s]] if t < 0 else (p.reward_goal if t == goal else rew[s][a] + p.gamma * v[cheb[t]])
    rng = random.Random(seed)
    max_steps = 4 * (w + h)
    eps = p.epsilon
    for _ in range(episodes):
        s = start
        for _t in range(max_steps):
            row = q[s]
            if rng.random() < eps:
                a = rng.randrange(8)
            else:
                best = max(row)
                a = rng.choice([i for i in range(8) if row[i] == best])
            t = nxt[s][a]
            if t < 0:
                r, t, done = p.reward_collision, s, False
            elif t == goal:
                r, done = p.reward_goal, True
            else:
                r, done = rew[s][a], False
            target = r if done else r + p.gamma * max(q[t])
            row[a] += p.alpha * (target - row[a])
            s = t
            if done:
                break
    route, s, seen = [start], start, {start}
    while s != goal:
        a = max(range(8), key=lambda i: q[s][i])
        t = nxt[s][a]
        if t < 0 or t in seen:
            return None, episodes
        seen.add(t)
        route.append(t)
        s = t
    return [(c % w + x0, c // w + y0) for c in route], episodes


def timed(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=500, help="episodes for the fixed-episode comparison")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()

    cases = []
    for seed in range(1, args.seeds + 1):
        g = random_map(200, 0.1, seed=seed)
        r = plan(g, (3, 3), (195, 195), planner="adaptive")
        segs = [s for s in find_unsafe_segments(g, r.path_cells) if s.sub_goal_index - s.sub_start_index >= 2]
        size = [np.ptp(r.path_cells[s.sub_start_index : s.sub_goal_index + 1], axis=0).prod() for s in segs]
        cases.append((seed, g, r.path_cells, segs[int(np.argsort(size)[len(size) // 2])], len(segs)))

    default = QLearningParams()
    fixed = QLearningParams(check_every=0, episodes=args.episodes)
    replan_segment(cases[0][1], cases[0][2], cases[0][3], params=default)  # compile / load the cache
    aq = PipelineParams(mode="adaptive+q")
    front_plan(Problem(cases[0][1], (3, 3), (195, 195), planner="pipeline", safety=PAPER, params=aq))

    rows = []
    for seed, g, path, seg, nseg in cases:
        rep = replan_segment(g, path, seg, params=default)
        t_default = timed(lambda: replan_segment(g, path, seg, params=default), args.repeats)
        t_ours = timed(lambda: replan_segment(g, path, seg, params=fixed), args.repeats)
        ours = replan_segment(g, path, seg, params=fixed)
        t0 = time.perf_counter()
        route, _ = python_qlearning(g, path, seg, fixed, args.episodes, seed)
        t_py = time.perf_counter() - t0
        door_t, door_q = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            dr = front_plan(Problem(g, (3, 3), (195, 195), planner="pipeline", safety=PAPER, params=aq))
            door_t.append(time.perf_counter() - t0)
            assert dr.pipeline is not None
            door_q.append(dr.pipeline.stage("qlearning").time_s)
        x0, y0, x1, y1 = rep.trace.window
        rows.append((seed, nseg, seg.sub_goal_index - seg.sub_start_index + 1, (x1 - x0 + 1) * (y1 - y0 + 1),
                     len(rep.trace.returns), t_default, t_ours, t_py, rep.accepted, ours.accepted, route is not None,
                     statistics.median(door_t), statistics.median(door_q)))

    print(f"typical segment per map (median window), 200x200 / 10%, start (3,3) goal (195,195); "
          f"fixed comparison at {args.episodes} episodes, early stop off")
    print(f"{'seed':>4} {'segs':>4} {'nodes':>5} {'window':>6} {'ep(def)':>7} {'default ms':>10} "
          f"{'numba ms':>9} {'python ms':>9} {'ratio':>6}  accepted(def/fixed/peer reaches) {'door ms':>8} {'door q ms':>9}")
    for s, nseg, nodes, win, ep, td, to, tp, a1, a2, a3, dt, dq in rows:
        print(f"{s:>4} {nseg:>4} {nodes:>5} {win:>6} {ep:>7} {td * 1e3:>10.2f} {to * 1e3:>9.2f} {tp * 1e3:>9.1f} "
              f"{tp / to:>6.0f}  {a1}/{a2}/{a3}{'':>18} {dt * 1e3:>8.2f} {dq * 1e3:>9.2f}")
    med = lambda i: statistics.median(r[i] for r in rows)  # noqa: E731
    print(f"median: default repair {med(5) * 1e3:.2f} ms (target < 20 ms); numba {med(6) * 1e3:.2f} ms vs "
          f"pure Python {med(7) * 1e3:.1f} ms at {args.episodes} episodes -> {statistics.median(r[7] / r[6] for r in rows):.0f}x "
          f"(target >= 20x)")
    print(f"front door (adaptive A* + Q-learning, whole path): median {med(11) * 1e3:.2f} ms per plan, of it "
          f"Q-learning {med(12) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
