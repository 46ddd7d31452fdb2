"""Benchmark: one DWA control step, ours (``core.control.dwa_step``) against a PythonRobotics-style
per-sample Python loop, in the same run on the same inputs.

Scenes (robot on its planned path, mid-run): the ROS ``depot`` map (0.05 m/cell), the bundled
coal-mine roadway ``tunnel:7`` (0.2 m/cell) and a cluttered paper random map ``random:50:0.2:3``
(1 m/cell), each with two moving obstacles near the robot. Both controllers sample the same
dynamic window (21 v x 31 omega = 651 pairs, the defaults), hold each pair for the 0.5 s horizon
(Sec 3.1) at the 0.1 s control period, and score heading to the same look-ahead point, clearance,
speed and distance to the path.

* ``ours``: ``dwa_step`` end to end (dynamic window, visible look-ahead, numba kernel with exact
  clearance to obstacle squares, braking tails, moving obstacles, the safety filter on (the
  default, :mod:`core.control.safety_filter`), the fan of candidates, the frozen ``DwaStep``);
  the map's clearance field is built once per map beforehand (``field``). ``no filter`` is the
  same step with ``DwaParams(safety_filter=False)``.
* ``peer``: the structure of PythonRobotics' ``dynamic_window_approach.py`` (``calc_dynamic_window``,
  two nested ``for`` loops over the samples, ``predict_trajectory`` stepping the Eq 17 motion with
  ``np.vstack``, ``calc_obstacle_cost`` as a distance matrix from the trajectory to the obstacle
  points), given the obstacle cell centres within 3 m as its point list (a local costmap) and the
  movers at their predicted positions. No braking tail (less work than ours).

Printed: median [ms] over the repetitions, and peer / ours (> 1 = ours faster). Target: ours under
1 ms and at least 20x faster than the peer.

Run: ``python benchmarks/bench_dwa.py`` (about 30 s; ``--repeats N`` for ours, peer runs N / 20).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath.core.control import DwaParams, RobotParams, RobotState, TrackPath, clearance_field, dwa_step  # noqa: E402
from spraypath.core.clearance import ClearanceField  # noqa: E402
from spraypath.core.control.dwa import dynamic_window, safety_bar, visible_target  # noqa: E402
from spraypath.core.control.scenario import plan_for_tracking  # noqa: E402
from spraypath.core.io import load_map  # noqa: E402

_ROS = [REPO.parent / "shared" / "benchmarks" / "ros_maps"]


# ------------------------------------------------------------------ the peer (PythonRobotics style)
def peer_motion(x, u, dt):
    """Eq 17, as PythonRobotics' ``motion`` (state [x, y, yaw, v, omega])."""
    x[0] += u[0] * math.cos(x[2]) * dt
    x[1] += u[0] * math.sin(x[2]) * dt
    x[2] += u[1] * dt
    x[3] = u[0]
    x[4] = u[1]
    return x


def peer_predict(x_init, v, y, p: DwaParams):
    x = np.array(x_init)
    traj = np.array(x)
    t = 0.0
    while t <= p.horizon_s - 1e-9:
        x = peer_motion(x, [v, y], p.dt_s)
        traj = np.vstack((traj, x))
        t += p.dt_s
    return traj


def peer_obstacle_cost(traj, ob, movers, p: DwaParams, r: RobotParams, bar: float):
    times = np.arange(len(traj)) * p.dt_s
    dx = traj[:, 0] - ob[:, 0][:, None]
    dy = traj[:, 1] - ob[:, 1][:, None]
    d = np.sqrt(dx**2 + dy**2)
    if len(movers):
        mx = movers[:, 0][:, None] + movers[:, 2][:, None] * times
        my = movers[:, 1][:, None] + movers[:, 3][:, None] * times
        dm = np.sqrt((traj[:, 0] - mx) ** 2 + (traj[:, 1] - my) ** 2) - movers[:, 4][:, None]
        d = np.vstack([d, dm])
    min_r = float(np.min(d))
    if min_r <= bar:
        return float("inf"), min_r
    return max(0.0, 1.0 - (min_r - bar) / p.clearance_influence_m), min_r


def peer_dwa(state: RobotState, target, ob, movers, window, p: DwaParams, r: RobotParams, bar: float, v_des: float):
    x = state.as_array()
    v_lo, v_hi, w_lo, w_hi = dynamic_window(state, r, p.dt_s)
    best, best_u = float("inf"), (0.0, 0.0)
    for v in np.linspace(v_lo, v_hi, p.n_v):
        for y in np.linspace(w_lo, w_hi, p.n_omega):
            traj = peer_predict(x, v, y, p)
            dxt, dyt = target[0] - traj[-1, 0], target[1] - traj[-1, 1]
            err = math.atan2(dyt, dxt) - traj[-1, 2]
            c_head = abs(math.atan2(math.sin(err), math.cos(err))) / math.pi
            c_speed = abs(v_des - traj[-1, 3]) / r.v_max_mps
            c_ob, _ = peer_obstacle_cost(traj, ob, movers, p, r, bar)
            c_path = float(np.min(np.hypot(window[:, 0] - traj[-1, 0], window[:, 1] - traj[-1, 1]))) / p.path_distance_scale_m
            cost = p.w_heading * c_head + p.w_clearance * c_ob + p.w_speed * c_speed + p.w_path * c_path
            if best >= cost:
                best, best_u = cost, (float(v), float(y))
    return best_u, best


# ------------------------------------------------------------------ scenes
def scene(name: str):
    if name == "depot":
        g = load_map(_ROS[0] / "depot.yaml")
        s, t = (60, 150), (540, 150)
    elif name == "tunnel":
        g = load_map("tunnel:7")
        s, t = g.meta["start"], g.meta["goal"]
    else:
        g = load_map("random:50:0.2:3")
        s, t = g.meta["start"], g.meta["goal"]
    pp = plan_for_tracking(g, s, t)
    path = TrackPath.from_points(pp.path_m)
    # the most demanding spot: the tightest point of the middle of the path
    ss = np.linspace(0.2, 0.8, 200) * path.length_m
    at = float(ss[int(np.argmin(clearance_field(g).at(path.points_at(ss))))])
    p0, p1 = path.point_at(at), path.point_at(at + 0.3)
    yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    state = RobotState(float(p0[0]), float(p0[1]), yaw, 0.8, 0.2)
    n = np.array([-math.sin(yaw), math.cos(yaw)])
    fwd = np.array([math.cos(yaw), math.sin(yaw)])
    movers = np.array([[*(p0 + 2.0 * fwd + 1.2 * n), *(-0.5 * n), 0.3],
                       [*(p0 + 3.0 * fwd - 1.5 * n), *(0.6 * n), 0.3]])
    return g, path, at, state, movers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=400, help="repetitions of ours (peer: repeats / 20, at least 5)")
    ap.add_argument("--ros-maps", default=None, help="folder holding depot.yaml (default: ../shared/benchmarks/ros_maps)")
    args = ap.parse_args()
    if args.ros_maps:
        _ROS[0] = Path(args.ros_maps)
    p, r = DwaParams(), RobotParams()
    print(f"DWA step: {p.n_v} x {p.n_omega} = {p.n_v * p.n_omega} samples, horizon {p.horizon_s} s, "
          f"control period {p.dt_s} s; ours x{args.repeats}, peer x{max(5, args.repeats // 20)}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'scene':<8} {'res':>5} {'field [ms]':>10} {'ob pts':>6} {'ours [ms]':>9} {'no filter':>9} {'peer [ms]':>9} "
          f"{'peer/ours':>9}  ours (v, w)      peer (v, w)")
    rows = []
    for name in ("depot", "tunnel", "random"):
        g, path, at, state, movers = scene(name)
        t0 = time.perf_counter()
        ClearanceField.build(g)  # what clearance_field(g) costs once per map (cached after)
        field_ms = (time.perf_counter() - t0) * 1e3
        f = clearance_field(g)
        d = dwa_step(state, path, movers, clearance=f, progress_s=at)  # warm-up (JIT cache load)
        ours, plain = [], []
        p_off = DwaParams(safety_filter=False)
        dwa_step(state, path, movers, clearance=f, progress_s=at, params=p_off)
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            d = dwa_step(state, path, movers, clearance=f, progress_s=at)
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dwa_step(state, path, movers, clearance=f, progress_s=at, params=p_off)
            plain.append(time.perf_counter() - t0)
        # the peer gets the same target, bar, desired speed and path window, and obstacle points
        c_static = float(f.at(state.xy))
        c_now = min(c_static, float((np.hypot(*(movers[:, :2] - state.xy).T) - movers[:, 4]).min()))
        bar = safety_bar(c_now, params=p, robot=r)
        target, _ = visible_target(path, state.xy, at, p.lookahead_m, f, bar=min(bar, c_static))
        window = path.window(at - 0.5, at + 4.0)
        v_des = min(r.v_max_mps, math.sqrt(2 * p.goal_slowdown * r.accel_mps2 * (path.length_m - at)))
        oc = g.obstacle_centres_m
        ob = oc[np.hypot(*(oc - state.xy).T) <= 3.0]
        peer = []
        for _ in range(max(5, args.repeats // 20)):
            t0 = time.perf_counter()
            u, _ = peer_dwa(state, target, ob, movers, window, p, r, bar, v_des)
            peer.append(time.perf_counter() - t0)
        mo, mp = statistics.median(ours) * 1e3, statistics.median(peer) * 1e3
        rows.append((name, mo, mp))
        mpl = statistics.median(plain) * 1e3
        print(f"{name:<8} {g.resolution:>5g} {field_ms:>10.1f} {len(ob):>6d} {mo:>9.3f} {mpl:>9.3f} {mp:>9.1f} {mp / mo:>8.0f}x"
              f"  ({d.v_mps:.2f}, {d.omega_radps:+.2f})    ({u[0]:.2f}, {u[1]:+.2f})   clearance {c_static:.2f} m, "
              f"{int(d.admissible.sum())} admissible")
    worst = max(mo for _, mo, _ in rows)
    ratio = min(mp / mo for _, mo, mp in rows)
    print(f"worst median ours {worst:.3f} ms (target < 1 ms: {'met' if worst < 1 else 'NOT met'}); "
          f"smallest speed-up {ratio:.0f}x (target >= 20x: {'met' if ratio >= 20 else 'NOT met'})")


if __name__ == "__main__":
    main()
