"""The Animate and Compare tabs wired into a real studio (StudioApp on port 0 and a headless fake
browser tab, studio.testing.FakeClient): compute off the event loop, frames drawn from the core
traces, the plots, cancel, the comparison's paths, and the recording export."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spraypath.core.io import save_map
from spraypath.studio.anim.frames import DwaFrames, QLearningFrames, SequenceFrames
from tests._anim_maps import small_tunnel


def _wait(cond, timeout_s=60.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from spraypath.studio.app import StudioApp
    from spraypath.studio.testing import FakeClient

    path = tmp_path_factory.mktemp("anim") / "small.npz"
    save_map(small_tunnel(), str(path))
    app = StudioApp(str(path), port=0, autosave=False, verbose=False, plan_on_connect=False)
    client = FakeClient(app.port)
    assert _wait(lambda: app.sessions and "compare" in next(iter(app.sessions.values())).extras, 30)
    session = next(iter(app.sessions.values()))
    from spraypath.core.safety.profile import SafetyParams

    # the paper profile (the Plan tab's Robot section): its cell thresholds give small_tunnel the
    # one unsafe segment the Q-learning animations need (the robot profile's path keeps 0.5 m)
    session.set_robot(safety=SafetyParams(profile="paper"))
    yield app, client, session
    client.close()
    app.stop()


def _compute(panel, kind):
    task = panel.start_compute(kind)
    assert task is not None and task.wait(90), f"{kind} did not finish"
    assert task.status == "done", (task.status, task.error)
    panel.player.pause()
    return task


def test_panels_are_registered_in_their_tabs(studio):
    _app, _client, s = studio
    assert {"animate", "compare"} <= set(s.extras["panels"])
    assert s.extras["animate"] is s.extras["panels"]["animate"]


def test_dwa_animation_drives_the_robot_node_along_the_trajectory(studio):
    _app, _client, s = studio
    p = s.extras["animate"]
    _compute(p, "dwa")
    assert isinstance(p.frames, DwaFrames)
    res = p.run.tracking.result
    assert p.player.n_frames == len(res.trajectory)
    robot = p.drawer.robot
    positions = []
    for n in (0, p.player.n_frames // 3, 2 * p.player.n_frames // 3, p.player.n_frames - 1):
        p.player.seek(n)
        assert p.player.index == n and p.h.frame.value == n
        assert np.allclose(robot.position[:2], res.trajectory[n, 1:3])
        positions.append(tuple(robot.position[:2]))
        assert f"frame {n + 1} / {p.player.n_frames}" in p.h.caption.content
    assert len(set(positions)) == 4  # it moved
    # the velocity plot holds the whole run with the cursor at the current step
    data = p.plots["dwa"].data
    assert np.array_equal(data[0], res.trajectory[:, 0]) and np.array_equal(data[1], res.trajectory[:, 4])
    assert int(np.argmax(data[3])) == p.player.n_frames - 1 and data[3].sum() == 1.0
    assert p.plots["dwa"].visible and not p.plots["q"].visible
    # the parked robot of the Plan view is hidden while the animation shows, and comes back after
    assert s.client.scene.get_handle_by_name("/sp/robot").visible is False
    p.clear()
    assert s.client.scene.get_handle_by_name("/sp/robot").visible is True
    assert p.drawer is None and p.player.n_frames == 0


def test_qlearning_animation_and_learning_curve(studio):
    _app, _client, s = studio
    p = s.extras["animate"]
    _compute(p, "qlearning")
    assert isinstance(p.frames, QLearningFrames)
    reps = p.run.pipeline.repair.repairs
    n = 3
    p.player.seek(n)
    f = p.frames.frame(n)
    x, ret, cursor = p.plots["q"].data
    assert np.array_equal(ret, np.asarray(reps[f.segment].trace.returns, dtype=np.float64))
    assert int(np.argmax(cursor)) == f.episode
    assert p.plots["q"].visible
    traj = p.drawer.nodes["traj"].points
    want = p.run.grid.cell_to_grid_m(f.trajectory)
    assert np.allclose(traj[: len(want) - 1, 0, :2], want[:-1], atol=1e-5)
    # step / step back / stepping pauses
    p.play()
    p.player.step(1)
    assert not p.player.playing and p.player.index == n + 1
    p.player.step(-1)
    assert p.player.index == n
    p.clear()


def test_whole_method_is_one_sequence_of_all_stages(studio):
    _app, _client, s = studio
    p = s.extras["animate"]
    _compute(p, "method")
    assert isinstance(p.frames, SequenceFrames)
    assert [pt.frames.kind for pt in p.frames.parts] == ["astar", "qlearning", "bspline", "dwa"]
    last = p.frames.n_frames - 1
    p.player.seek(last)
    assert "4. DWA tracking" in p.h.caption.content
    # earlier stages show their result while the robot drives: the repaired route and the B-spline
    d = p.drawer
    assert d.part == 3 and d.drawers[1].frame_root.visible and d.drawers[2].frame_root.visible
    p.player.seek(0)
    assert d.part == 0 and not d.drawers[3].frame_root.visible
    p.clear()


def test_cancel_drops_the_run(studio):
    _app, _client, s = studio
    p = s.extras["animate"]
    p.clear()
    task = p.start_compute("method")
    assert p.cancel()
    assert task.wait(90)
    assert task.status == "cancelled" and p.frames is None and p.drawer is None
    assert "Cancelled" in p.h.status.content


def test_compare_panel_draws_two_paths_and_the_table(studio):
    _app, _client, s = studio
    c = s.extras["compare"]
    task = c.start(["traditional", "adaptive"])
    assert task.wait(60) and task.status == "done"
    cmp = c.comparison
    assert len(c.path_nodes) == 2
    paths = [n for n in c.nodes if "/path" in n.name]
    for h, e in zip(paths, cmp.entries):
        assert np.allclose(h.points[:, 0, :2], e.path_m[:-1], atol=1e-5)
    colours = {tuple(np.asarray(h.colors).reshape(-1, 3)[0]) for h in paths}
    assert len(colours) == 2  # distinct colours
    assert "Traditional A*" in c.h.table.content and "Adaptive A*" in c.h.table.content
    c.clear()
    assert c.path_nodes == [] and c.h.table.content == ""


def test_recording_holds_the_animation_in_time(studio):
    from spraypath.studio.anim.recording import decode_recording, frame_schedule, recording_bytes

    _app, _client, s = studio
    p = s.extras["animate"]
    _compute(p, "dwa")
    frames = p.frames
    data = recording_bytes(s, frames, grid=p.run.grid, max_frames=60)
    doc = decode_recording(data)
    sched = frame_schedule(frames, max_frames=60)
    assert doc["durationSeconds"] == pytest.approx(sum(dt for _, dt in sched))
    times = [t for t, _ in doc["messages"]]
    assert times == sorted(times) and times[-1] > 0
    # robot pose updates are recorded at increasing times
    robot_updates = [(t, m["position"]) for t, m in doc["messages"]
                     if m.get("type") == "SetPositionMessage" and m.get("name") == "/sp/ext/anim/robot"]
    assert len({t for t, _ in robot_updates}) > 10  # (an unchanged pose is not re-sent)
    traj = p.run.tracking.result.trajectory
    starts = np.concatenate([[0.0], np.cumsum([dt for _, dt in sched])])
    for t, pos in robot_updates:  # each recorded pose is the trajectory row of the frame shown then
        i = int(np.searchsorted(starts, t + 1e-6, side="right")) - 1
        k = sched[max(i, 0)][0]
        assert np.allclose(pos[:2], traj[frames.frame(k).step, 1:3])
    p.clear()


def test_export_sends_a_standalone_html_download(studio):
    _app, client, s = studio
    p = s.extras["animate"]
    _compute(p, "astar")
    mark = client.mark()
    p.export(html=True)
    assert _wait(lambda: "FileTransferStartDownload" in client.types_since(mark), 60)
    assert "Exported" in p.h.status.content and "-run.html" in p.h.status.content
    p.clear()
