"""Each animation's frames come from the core traces: step n shows what the trace holds at n
(studio.anim.frames), and the drawers (studio.anim.draw) put exactly that into a real viser scene by
updating a fixed set of nodes."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from spraypath.core.planners import plan
from spraypath.studio.anim.frames import AStarFrames, BSplineFrames, DwaFrames, QLearningFrames, SequenceFrames, strided_steps
from spraypath.studio.session import default_endpoints
from tests._anim_maps import small_tunnel


@pytest.fixture(scope="module")
def world():
    from spraypath.core.control.scenario import run_tracking
    from spraypath.core.safety import PipelineParams, run_pipeline
    from spraypath.core.safety.profile import SafetyParams

    g = small_tunnel()
    s, t = default_endpoints(g)
    # the paper profile: on this 0.4 m map its cell thresholds give the Q-learning frames a segment
    pr = run_pipeline(g, s, t, params=PipelineParams(safety=SafetyParams(profile="paper")))
    tr = run_tracking(g, s, t, seed=0)
    assert pr.success and pr.repair is not None and len(pr.repair.repairs) >= 1
    assert tr.result is not None
    return {"grid": g, "start": s, "goal": t, "pipeline": pr, "tracking": tr}


def test_strided_steps_keeps_ends_and_bounds_count():
    assert strided_steps(0, 10).tolist() == []
    assert strided_steps(5, 10).tolist() == [0, 1, 2, 3, 4]
    s = strided_steps(1000, 50)
    assert s[0] == 0 and s[-1] == 999 and len(s) <= 50 and np.all(np.diff(s) > 0)
    with pytest.raises(ValueError):
        strided_steps(5, 1)


# ------------------------------------------------------------------ A*
@pytest.mark.parametrize("planner", ["adaptive", "traditional"])
def test_astar_frame_n_is_the_expansion_prefix(world, planner):
    g, s, t = world["grid"], world["start"], world["goal"]
    r = plan(g, s, t, planner=planner)
    fr = AStarFrames(r, max_frames=30)
    tr = r.trace
    e = len(tr.expanded_cells)
    assert fr.n_frames <= 30 and fr.counts[0] == 0 and fr.counts[-1] == e
    assert np.all(np.diff(fr.counts) >= 0)
    for n in range(fr.n_frames):
        f = fr.frame(n)
        k = int(fr.counts[n])
        assert f.n_expanded == k
        assert np.array_equal(f.expanded_cells, tr.expanded_cells[:k])
        if planner == "adaptive":
            assert np.array_equal(f.connectivity, tr.connectivity[:k])
            if k:
                assert f.current == tuple(tr.expanded_cells[k - 1]) and f.current_connectivity == int(tr.connectivity[k - 1])
                assert f.current_connectivity in (5, 8, 13, 16)
        else:
            assert len(f.connectivity) == 0 and f.current_connectivity is None
        assert f.final == (n == fr.n_frames - 1)
        assert len(f.path_cells) == (len(r.path_cells) if f.final else 0)
    last = fr.frame(fr.n_frames - 1)
    assert np.array_equal(last.path_cells, r.path_cells) and np.array_equal(last.open_cells, tr.open_cells)
    with pytest.raises(IndexError):
        fr.frame(fr.n_frames)


# ------------------------------------------------------------------ Q-learning
def test_qlearning_frames_follow_each_segment_trace(world):
    rep = world["pipeline"].repair
    fr = QLearningFrames(rep, max_episode_frames=25, walk_episodes=0)
    expect = sum(min(25, len(r.trace.episodes)) + 1 for r in rep.repairs)
    assert fr.n_frames == expect
    seen_segments = []
    for n in range(fr.n_frames):
        f = fr.frame(n)
        r = rep.repairs[f.segment]
        tr = r.trace
        assert f.window == tuple(tr.window)
        assert np.array_equal(f.old_cells, r.old_cells)
        if not f.final:
            j = f.kept
            assert f.episode == int(tr.episodes[j])
            assert np.array_equal(f.trajectory, tr.trajectory(j))
            assert np.array_equal(f.returns, tr.returns[: f.episode + 1])
            assert f.agent == tuple(tr.trajectory(j)[-1])
            assert len(f.greedy_cells) == 0
        else:
            assert f.episode == len(tr.returns) - 1
            assert np.array_equal(f.greedy_cells, r.new_cells)
            assert np.array_equal(f.returns, tr.returns)
            assert len(f.trajectory) == 0
            seen_segments.append(f.segment)
    assert seen_segments == list(range(len(rep.repairs)))  # one result frame per segment, in order
    # frames of one segment are in episode order, first and last kept
    f0 = [fr.frame(n) for n in range(fr.n_frames) if fr.frame(n).segment == 0 and not fr.frame(n).final]
    eps = [f.episode for f in f0]
    assert eps == sorted(eps) and eps[0] == int(rep.repairs[0].trace.episodes[0])
    assert eps[-1] == int(rep.repairs[0].trace.episodes[-1])


def test_qlearning_frames_show_the_greedy_route_of_that_episode(world):
    # issue 6: at an episode frame, the latest greedy route the kernel rolled out at or before it
    rep = world["pipeline"].repair
    fr = QLearningFrames(rep, max_episode_frames=40, walk_episodes=1)
    shown = 0
    for n in range(fr.n_frames):
        f = fr.frame(n)
        tr = f.repair.trace
        if f.final:
            assert len(f.greedy_now_cells) == 0 and f.greedy_now_episode == -1
            continue
        earlier = np.nonzero(tr.greedy_episodes <= f.episode)[0]
        if len(earlier) == 0:
            assert len(f.greedy_now_cells) == 0 and f.greedy_now_episode == -1
            continue
        i = int(earlier[-1])
        assert f.greedy_now_episode == int(tr.greedy_episodes[i]) <= f.episode
        assert np.array_equal(f.greedy_now_cells, tr.greedy_points[i, : tr.greedy_lengths[i]])
        assert tuple(f.greedy_now_cells[0]) == f.repair.segment.sub_start
        shown += 1
    assert shown > 0
    for r in rep.repairs:  # the last check's route is the result when learning stopped at a check
        tr = r.trace
        if len(tr.greedy_episodes) and int(tr.greedy_episodes[-1]) == len(tr.returns) - 1 and len(r.new_cells) <= tr.greedy_points.shape[1]:
            assert np.array_equal(tr.greedy_route(len(tr.greedy_episodes) - 1), r.new_cells)


def test_qlearning_walked_episodes_move_the_agent_along_the_trajectory(world):
    rep = world["pipeline"].repair
    fr = QLearningFrames(rep, max_episode_frames=25, walk_episodes=1, max_walk_frames=50)
    tr = rep.repairs[0].trace
    full = tr.trajectory(0)
    walk = [fr.frame(n) for n in range(fr.n_frames) if fr.frame(n).segment == 0 and fr.frame(n).kept == 0]
    assert len(walk) == len(full) - 1  # one frame per step of the first episode (short: no thinning)
    for i, f in enumerate(walk):
        assert np.array_equal(f.trajectory, full[: i + 2])  # a prefix of the episode's trajectory
        assert f.agent == tuple(full[i + 1])
        assert f.episode == int(tr.episodes[0])
    assert len({f.agent for f in walk}) > 1  # the agent moves
    last = [fr.frame(n) for n in range(fr.n_frames) if fr.frame(n).segment == 0 and fr.frame(n).kept == len(tr.episodes) - 1]
    assert np.array_equal(last[-1].trajectory, tr.trajectory(len(tr.episodes) - 1))


# ------------------------------------------------------------------ B-spline
def test_bspline_frames_draw_the_curve_out(world):
    sm = world["pipeline"].smooth
    fr = BSplineFrames(sm, max_frames=12)
    assert fr.n_frames <= 12
    prev = -1
    for n in range(fr.n_frames):
        f = fr.frame(n)
        assert np.array_equal(f.curve_m, sm.points_m[: f.n_samples])
        assert f.n_samples >= prev
        prev = f.n_samples
        assert np.array_equal(f.control_points_m, sm.control_points_m)
    assert fr.frame(0).n_samples == 0 and fr.frame(fr.n_frames - 1).n_samples == len(sm.points_m)


# ------------------------------------------------------------------ DWA
def test_dwa_frame_n_is_trajectory_row_n(world):
    res = world["tracking"].result
    fr = DwaFrames(res, scenario=world["tracking"].scenario)
    assert fr.n_frames == len(res.trajectory)
    plan_t = [t for t, _ in res.plans]
    for n in range(0, fr.n_frames, 7):
        f = fr.frame(n)
        row = res.trajectory[f.step]
        assert f.step == n and f.t_s == row[0]
        assert f.pose == (row[1], row[2], row[3]) and (f.v_mps, f.omega_radps) == (row[4], row[5])
        assert np.array_equal(f.trail_m, res.trajectory[: n + 1, 1:3])
        assert np.array_equal(f.movers_m, res.mover_positions[n])
        assert f.n_sensed == int(np.count_nonzero(res.sensed_times_s <= row[0] + 1e-9))
        assert np.array_equal(f.sensed_cells, res.sensed_cells[: f.n_sensed])
        ok = np.isfinite(res.fan[n]).all(axis=(1, 2))
        assert np.array_equal(f.fan_m, res.fan[n][ok])
        ch = res.chosen[n]
        assert np.array_equal(f.chosen_m, ch[np.isfinite(ch).all(axis=1)])
        assert f.plan_index == max(i for i, t in enumerate(plan_t) if t <= row[0] + 1e-9)
        assert all(e.t_s <= row[0] + 1e-9 for e in f.events)
        assert len(f.events) == sum(e.t_s <= row[0] + 1e-9 for e in res.events)
    # the unknown obstacle appears: nothing sensed at the start, every sensed cell by the end
    assert fr.frame(0).n_sensed == int(np.count_nonzero(res.sensed_times_s <= 0))
    assert fr.frame(fr.n_frames - 1).n_sensed == len(res.sensed_cells)
    # the mover moves
    if res.mover_positions.shape[1]:
        assert not np.allclose(fr.frame(0).movers_m, fr.frame(fr.n_frames - 1).movers_m)
    t, v, w = fr.velocity_series()
    assert np.array_equal(t, res.trajectory[:, 0]) and np.array_equal(v, res.trajectory[:, 4]) and np.array_equal(w, res.trajectory[:, 5])


def test_dwa_frames_strided_keep_first_and_last(world):
    res = world["tracking"].result
    fr = DwaFrames(res, max_frames=20)
    assert fr.n_frames <= 20 and fr.frame(0).step == 0 and fr.frame(fr.n_frames - 1).step == len(res.trajectory) - 1


# ------------------------------------------------------------------ sequence
def test_sequence_locates_parts(world):
    pr = world["pipeline"]
    a, q, b = AStarFrames(pr.plan), QLearningFrames(pr.repair), BSplineFrames(pr.smooth)
    seq = SequenceFrames([("a", a), ("empty", None), ("q", q), ("b", b)])
    assert seq.n_frames == a.n_frames + q.n_frames + b.n_frames and len(seq.parts) == 3
    assert seq.locate(0) == (0, 0)
    assert seq.locate(a.n_frames - 1) == (0, a.n_frames - 1)
    assert seq.locate(a.n_frames) == (1, 0)
    assert seq.locate(seq.n_frames - 1) == (2, b.n_frames - 1)
    i, f = seq.frame(a.n_frames + 3)
    assert i == 1 and f.index == 3


# ------------------------------------------------------------------ drawers in a real viser scene
@pytest.fixture(scope="module")
def server():
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    with contextlib.redirect_stdout(io.StringIO()):
        srv.stop()


def _names(server):
    return set(server.scene._handle_from_node_name)


def test_dwa_drawer_moves_the_robot_and_shows_sensed_cells_without_new_nodes(world, server):
    from spraypath.studio.anim.draw import DwaDrawer

    res = world["tracking"].result
    fr = DwaFrames(res, scenario=world["tracking"].scenario)
    d = DwaDrawer(server.scene, world["grid"], fr, "/sp/ext/test_dwa")
    try:
        d.show(0)
        names = _names(server)
        seen = set()
        for n in range(0, fr.n_frames, max(1, fr.n_frames // 15)):
            f = d.show(n)
            assert np.allclose(d.robot.position[:2], f.pose[:2])
            seen.add(tuple(np.round(d.robot.position[:2], 6)))
            for i in range(len(f.movers_m)):
                assert np.allclose(d.nodes[f"mover{i}"].position[:2], f.movers_m[i])
            for upto, key in d._groups:
                assert d.nodes[key].visible == (f.n_sensed >= upto)
        assert len(seen) > 5  # the robot node moved
        assert _names(server) == names  # frames update nodes, never add them
        d.show(fr.n_frames - 1)
        assert all(d.nodes[k].visible for _, k in d._groups)
    finally:
        d.remove()


def test_astar_drawer_texture_holds_the_expanded_prefix(world, server):
    from spraypath.studio.anim.draw import AStarDrawer
    from spraypath.studio.scene.overlays import CONNECTIVITY_COLOURS

    g, s, t = world["grid"], world["start"], world["goal"]
    r = plan(g, s, t, planner="adaptive")
    fr = AStarFrames(r, max_frames=10)
    d = AStarDrawer(server.scene, g, fr, "/sp/ext/test_astar", max_px=g.width)  # 1 px per cell
    try:
        for n in (0, fr.n_frames // 2, fr.n_frames - 2):
            f = d.show(n)
            img = d.nodes["expanded"].image
            assert img.shape[:2] == (g.height, g.width)
            painted = img[..., 3] > 0
            assert painted.sum() == len({tuple(c) for c in f.expanded_cells})
            for (x, y), k in zip(f.expanded_cells, f.connectivity):
                # row y of the texture is grid row y (viser draws image row 0 at the plane's -y edge)
                assert tuple(img[y, x, :3]) == CONNECTIVITY_COLOURS[int(k)]
        d.show(fr.n_frames - 1)
        assert d.nodes["path"].visible
    finally:
        d.remove()


def test_qlearning_drawer_trajectory_and_result(world, server):
    from spraypath.studio.anim.draw import QLearningDrawer

    g = world["grid"]
    rep = world["pipeline"].repair
    fr = QLearningFrames(rep, max_episode_frames=10)
    d = QLearningDrawer(server.scene, g, fr, "/sp/ext/test_q", policy=True, max_q=True)
    try:
        f = d.show(1)
        pts = d.nodes["traj"].points
        want = g.cell_to_grid_m(f.trajectory)
        m = len(want) - 1
        assert np.allclose(pts[:m, 0, :2], want[:-1], atol=1e-5) and np.allclose(pts[:m, 1, :2], want[1:], atol=1e-5)
        assert np.allclose(d.nodes["agent"].position[:2], g.cell_to_grid_m(f.agent))
        late = next((n for n in range(fr.n_frames) if len(fr.frame(n).greedy_now_cells) >= 2), None)
        if late is not None:  # the current greedy route is drawn while learning
            f = d.show(late)
            want = g.cell_to_grid_m(f.greedy_now_cells)
            pts = d.nodes["greedy_now"].points
            m = len(want) - 1
            assert d.nodes["greedy_now"].visible and np.allclose(pts[:m, 0, :2], want[:-1], atol=1e-5)
        last = next(n for n in range(fr.n_frames) if fr.frame(n).segment == 0 and fr.frame(n).final)
        f = d.show(last)
        assert f.final and d.nodes["greedy"].visible and d.nodes["arrows"].visible and d.nodes["heat"].visible
        pol = rep.repairs[0].trace.policy
        assert len(d.nodes["arrows"].points) == int(np.count_nonzero(pol >= 0))
    finally:
        d.remove()


def test_tracking_through_placed_obstacles_uses_them(world):
    """Obstacles placed in the studio (Map tab) replace the Sec 4.4 ones: the world holds exactly
    them, and the animation's frames come from that run."""
    from spraypath.core.control.tracking_run import placed_world
    from spraypath.studio.anim.runs import tracking_run
    from spraypath.studio.session import PlacedObstacle

    g, s, t = world["grid"], world["start"], world["goal"]
    path = world["tracking"].plan.path_m
    mid = path[len(path) // 2]
    placed = (PlacedObstacle("unknown", float(mid[0]), float(mid[1]), radius_m=0.4),
              PlacedObstacle("moving", float(path[len(path) // 4][0]), float(path[len(path) // 4][1]) + 1.0,
                             radius_m=0.3, heading_rad=-1.57, speed_mps=0.3))
    w = placed_world(g, placed)
    assert len(w.movers) == 1 and w.movers[0].velocity_mps[1] < 0 and len(w.unknown_cells) >= 1
    centres = g.cell_to_grid_m(w.unknown_cells)
    assert np.all(np.hypot(*(centres - mid).T) <= 0.4 + g.resolution)
    run = tracking_run(g, s, t, placed=placed)
    assert run.scenario is not None and np.array_equal(run.scenario.world.unknown_cells, w.unknown_cells)
    res = run.result
    assert res.mover_positions.shape[1] == 1
    assert np.allclose(res.mover_positions[0, 0], placed[1].xy)
    fr = DwaFrames(res, scenario=run.scenario)
    assert np.array_equal(fr.frame(fr.n_frames - 1).sensed_cells, res.sensed_cells)
