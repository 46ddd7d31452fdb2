"""Hangs from extreme values: every long computation is bounded, refused with the numbers, or
stoppable (Cancel, SIGTERM), and the edit thread's ray walk ends within the map (SECURITY.md)."""

from __future__ import annotations

import math
import functools
import os
import random
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spraypath.core.clearance import squares
from spraypath.core.clearance.squares import MAX_FOOTPRINT_RADIUS_CELLS, footprint_radius_cells
from spraypath.core.control import DwaParams
from spraypath.core.control.dwa import MAX_ROLLOUT_POINTS, check_rollout_budget, rollout_points
from spraypath.core.generators import TunnelParams, tunnel_map
from spraypath.core.grid import MAX_RESOLUTION_M, MIN_RESOLUTION_M, GridMap
from spraypath.core.io import MapFormatError, load_map
from spraypath.core.params import param_specs
from spraypath.core.robot import RobotParams
from spraypath.core.safety import BSplineParams, QLearningParams
from spraypath.core.safety.bspline import _samples_per_span, smooth_bspline
from spraypath.studio.cli import main
from spraypath.studio.scene import geometry
from spraypath.studio.scene.geometry import ray_to_cell
from spraypath.studio.testing import FakeClient, wait_for

REPO = Path(__file__).resolve().parent.parent


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# ============================================================== A: the footprint threshold
def _plain_scan_footprint(radius_m: float, resolution_m: float) -> float:
    """The threshold as it was computed before: every square within r + 3 cells, in Python. The
    oracle for the compiled annulus scan (same distance functions, same tolerances)."""
    r = float(radius_m) / float(resolution_m)
    if r == 0.0:
        return 0.0
    worst = -1.0
    k = int(math.ceil(r)) + 3
    for (mx, my), cells in squares._MOVES:
        for ox in range(-k, k + mx + 1):
            for oy in range(-k, k + my + 1):
                if (ox, oy) in cells:
                    continue
                if squares._segment_square(0.0, 0.0, float(mx), float(my), ox, oy) < r - 1e-12:
                    worst = max(worst, min(squares._point_square(float(cx), float(cy), ox, oy) for cx, cy in cells))
    return r if worst < r - 1e-12 else worst + 1e-9


def _boundary_radii() -> list[float]:
    """Radii [cells] at which a square's distance to a move's cells or segment is exactly r: the
    lattice distances hypot(i - 1/2, j - 1/2), hypot(i - 1/2, 0), the diagonal's and the knight's
    distances to corners, and each a hair either side of the 1e-12 tolerance."""
    base = set()
    for i in range(0, 7):
        for j in range(0, 7):
            fi, fj = max(i - 0.5, 0.0), max(j - 0.5, 0.0)
            base.add(math.hypot(fi, fj))
    base |= {math.sqrt(0.5), 1 / math.sqrt(5), 1.5 / math.sqrt(5), 2.5 / math.sqrt(5), 0.5 * math.sqrt(2)}
    out = []
    for b in sorted(base):
        if 0 < b < 9:
            out += [b, b - 1e-12, b + 1e-12, b - 3e-12, b + 3e-12, math.nextafter(b, 0), math.nextafter(b, 10)]
    return out


def test_footprint_threshold_is_the_plain_scans_value_on_random_and_boundary_radii():
    rng = random.Random(29)
    cases = [(r, 1.0) for r in _boundary_radii()]
    cases += [(rng.uniform(0.0, 9.0), 1.0) for _ in range(60)]
    cases += [(rng.uniform(0.05, 1.2), rng.choice([0.05, 0.1, 0.2, 0.25])) for _ in range(40)]
    mismatched = []
    for radius, res in cases:
        footprint_radius_cells.cache_clear()
        new, old = footprint_radius_cells(radius, res), _plain_scan_footprint(radius, res)
        if new != old:
            mismatched.append((radius, res, new, old))
    assert len(cases) > 200 and mismatched == []


def test_footprint_threshold_scales_to_the_cap_and_refuses_beyond_it_naming_the_numbers():
    footprint_radius_cells.cache_clear()
    r = footprint_radius_cells(0.5 * MAX_FOOTPRINT_RADIUS_CELLS, 0.5)  # exactly the cap, in O(r)
    assert r >= MAX_FOOTPRINT_RADIUS_CELLS
    with pytest.raises(ValueError, match=r"robot radius of 20 m is 2000 cells at 0\.01 m/cell, more than the 500 cells"):
        footprint_radius_cells(20.0, 0.01)
    with pytest.raises(ValueError, match="more than the 500 cells"):
        footprint_radius_cells(50.0, 0.01)  # the studio's largest robot on its finest new map


def test_a_20_m_robot_on_a_1_cm_map_is_one_line_and_exit_2(capsys):
    rc, _, err = run(capsys, "plan", "random:100:0.1:1:0.01", "--robot-radius", "20")
    assert rc == 2 and "radius + margin of 20.1 m is 2010 cells at 0.01 m/cell" in one_line(err)


def test_the_robots_radius_plus_margin_is_held_to_the_cap_before_planning(capsys):
    # 0.45 m + 0.1 m at 1 mm/cell: the radius alone fits, radius + margin (550 cells) does not
    rc, _, err = run(capsys, "plan", "random:50:0.0:1:0.001", "--robot-radius", "0.45", "--margin", "0.1")
    assert rc == 2 and "radius + margin of 0.55 m is 550 cells" in one_line(err)


# ------------------------------------------------------------------ map resolution
@pytest.mark.parametrize("res", [1e-300, 1e-45, 5e-5, 1e4, 1e300])
def test_gridmap_refuses_a_resolution_outside_its_documented_range(res):
    with pytest.raises(ValueError, match=r"resolution must be a finite number in \[0.0001, 1000\] m/cell"):
        GridMap(np.zeros((3, 3), bool), resolution=res)
    GridMap(np.zeros((3, 3), bool), resolution=MIN_RESOLUTION_M)
    GridMap(np.zeros((3, 3), bool), resolution=MAX_RESOLUTION_M)


def _ros_pair(tmp_path: Path, resolution: str) -> Path:
    (tmp_path / "m.pgm").write_bytes(b"P5\n3 2\n255\n" + bytes([255, 255, 0, 255, 255, 255]))
    y = tmp_path / "m.yaml"
    y.write_text(f"image: m.pgm\nresolution: {resolution}\norigin: [0, 0, 0]\n")
    return y


@pytest.mark.parametrize("res", ["1e-300", "1e-45", "0", "1e5"])
def test_a_yaml_map_with_an_extreme_resolution_is_one_line_and_exit_2(res, tmp_path, capsys):
    y = _ros_pair(tmp_path, res)
    with pytest.raises(MapFormatError, match=r"'resolution' must be a finite number in \[0.0001, 1000\] m/cell"):
        load_map(y)
    rc, _, err = run(capsys, "plan", y, "--start", "0,0", "--goal", "2,1")
    assert rc == 2 and "m.yaml: 'resolution' must be a finite number in [0.0001, 1000] m/cell" in one_line(err)


def test_a_bag_map_at_1e_45_m_per_cell_is_refused_at_load():
    from spraypath.core.io import rosbag

    if not rosbag.rosbags_available():
        pytest.skip("rosbags not installed")
    msg = rosbag.grid_to_occupancy_grid(GridMap(np.zeros((4, 5), bool), resolution=0.05))
    msg.info.resolution = np.float32(1e-45)  # as a hostile bag stores it (a float32 denormal)
    with pytest.raises(MapFormatError, match=r"bag: resolution must be a finite number in \[0.0001, 1000\] m/cell"):
        rosbag.occupancy_grid_to_grid(msg, source="bag")


def test_a_random_map_spec_at_1e_45_m_per_cell_is_one_line_and_exit_2(capsys):
    rc, _, err = run(capsys, "plan", "random:100:0.1:1:1e-45")
    assert rc == 2 and "resolution must be a finite number in [0.0001, 1000] m/cell" in one_line(err)


def test_the_studios_offered_robot_and_map_ranges_finish():
    """The GUI offers a radius up to 50 m and new maps down to 0.01 m/cell: that corner is refused
    at once with the numbers (a planned outcome with an error), not hours of scanning."""
    from spraypath.studio.plan_service import PlanRequest, run_plan

    spec = param_specs(RobotParams)["radius_m"]
    assert spec.hi == 50.0  # the panel's maximum (studio/panels/plan.py) is the field's
    g = load_map("random:100:0.1:1:0.01")
    out = run_plan(PlanRequest("adaptive", g, (3, 3), (95, 95), robot=RobotParams(radius_m=50.0)))
    assert not out.success and "cells at 0.01 m/cell, more than the 500 cells" in out.error


# ============================================================== B: Cancel and SIGTERM
@pytest.fixture
def pid_dir(tmp_path, monkeypatch):
    d = tmp_path / "pids"
    d.mkdir()
    monkeypatch.setenv("SPRAYPATH_TEST_PID_DIR", str(d))
    return d


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text().split("State:")[1].split()[0]
    except (OSError, IndexError):
        return True
    return state in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.slow
def test_cancel_in_the_studio_kills_the_planning_computation_and_drops_its_result(pid_dir, monkeypatch, tmp_path):
    """The studio's Cancel button, with the studio's own planning set-up: the computation's process
    is gone afterwards (a plan on a thread would go on: its pid would be this one's) and no result
    is shown."""
    import spraypath.studio.plan_service as planning
    from spraypath.studio.app import StudioApp
    from spraypath.studio.testing import spinning_plan

    real = planning.start_child
    # the pid folder travels with the target: a forkserver child has the environment the
    # forkserver started with (an earlier test may have started it), not this test's
    spin = functools.partial(spinning_plan, pid_dir=str(pid_dir))
    monkeypatch.setattr(planning, "start_child", lambda req, target=None: real(req, target=spin))
    monkeypatch.setattr(planning, "run_plan", spin)  # should a plan run on a thread after all
    app = StudioApp("random:30:0.1:1", port=0, workspace=tmp_path / "ws", verbose=False, plan_on_connect=False)
    c = None
    try:
        c = FakeClient(app.port, storage={})
        s = wait_for(lambda: list(app.sessions.values())[:1])[0]
        wait_for(lambda: "ready" in s.extras)
        statuses, plans = [], []
        s.on("plan_status", lambda status, **kw: statuses.append(status))
        s.on("plan", lambda outcome: plans.append(outcome))
        s.request_plan()
        pid = int(wait_for(lambda: [p.name for p in pid_dir.iterdir()][:1], timeout=120)[0])
        assert pid != os.getpid() and not _gone(pid)  # computing, in a process of its own
        c.send_gui(s.extras["toolbar"]["actions"]._impl.uuid, {"value": "Cancel"})  # the toolbar's Cancel
        wait_for(lambda: _gone(pid), timeout=30)  # Cancel ended the computation itself
        assert s.worker.wait_idle(30)
        assert plans == [] and statuses[-1] == "cancelled"
    finally:
        (pid_dir / "stop").write_text("")
        if c is not None:
            c.close()
        app.stop()


def _launch_studio(tmp_path: Path, patch: str, *, initial_plan: bool) -> subprocess.Popen:
    """The real studio command, after ``patch`` (Python run first, in its process)."""
    script = tmp_path / "launch.py"
    script.write_text(textwrap.dedent(patch) + textwrap.dedent(f"""
        import sys
        from spraypath.studio.cli import main
        if __name__ == "__main__":  # planning children re-import this module: only the studio runs it
            sys.exit(main(["studio", "random:40:0.1:1", "--port", "0", "--workspace", {str(tmp_path / 'ws')!r}]))
        """))
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1",
               SPRAYPATH_STUDIO_INITIAL_PLAN="1" if initial_plan else "0")
    return subprocess.Popen([sys.executable, str(script)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _port(proc: subprocess.Popen) -> int:
    line = proc.stdout.readline()
    assert line.startswith("spraypath studio: http://127.0.0.1:"), line + proc.stderr.read()
    return int(line.split(":")[-1].strip().split("/")[0].split()[0])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.slow
def test_sigterm_stops_the_studio_within_a_bound_while_a_long_plan_runs(tmp_path, pid_dir):
    proc = _launch_studio(tmp_path, """
        import spraypath.studio.plan_service as planning
        from spraypath.studio.testing import spinning_plan
        _real = planning.start_child
        planning.start_child = lambda req, target=None: _real(req, target=spinning_plan)
        """, initial_plan=True)
    try:
        c = FakeClient(_port(proc), storage={})  # the tab's plan-on-connect starts the long plan
        try:
            pid = int(wait_for(lambda: [p.name for p in pid_dir.iterdir()][:1], timeout=180)[0])
            assert not _gone(pid)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(20) == 0  # a hang here raises TimeoutExpired
        finally:
            c.close()
        wait_for(lambda: _gone(pid), timeout=20)  # and the computation went with it
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


@pytest.mark.slow
def test_sigterm_stops_the_studio_while_an_edit_never_returns(tmp_path):
    marker = tmp_path / "stuck"
    proc = _launch_studio(tmp_path, f"""
        from pathlib import Path
        import spraypath.studio.session  # noqa: F401 - loads the submodule read below
        from spraypath import studio
        def _stuck_toggle(self, cell):
            Path({str(marker)!r}).write_text("")
            while True:
                pass
        studio.session.Session.toggle = _stuck_toggle
        """, initial_plan=False)
    try:
        c = FakeClient(_port(proc), storage={})
        try:
            c.wait_quiet(1.0, timeout_s=120, since=0)
            c.click_cell(load_map("random:40:0.1:1"), (20, 20))
            wait_for(marker.exists, timeout=60)  # the tab's edit thread is stuck for good
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(20) == 0
        finally:
            c.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


@pytest.mark.slow
def test_a_pipeline_plan_in_a_child_reports_its_stages_as_progress():
    from spraypath.studio.plan_service import PlanWorker
    from spraypath.studio.session import MapState, Session

    g = load_map("tunnel:7")
    s = Session(MapState(g, tuple(g.meta["start"]), tuple(g.meta["goal"])), session_id="progresssession")
    s.planner = "pipeline"
    s.worker = PlanWorker(s, process_threshold_cells=0)
    seen, plans = [], []
    s.on("plan_status", lambda status, message="", progress=None: seen.append((status, message, progress)))
    s.on("plan", lambda outcome: plans.append(outcome))
    try:
        s.request_plan()
        assert s.worker.wait_idle(180)
        staged = [(m, p) for st_, m, p in seen if st_ == "running" and p is not None]
        assert [p for _, p in staged] == sorted(p for _, p in staged) and len(staged) >= 3
        assert any("B-spline" in m for m, _ in staged) and any("A* search" in m for m, _ in staged)
        assert plans and plans[-1].success and plans[-1].grid is s.grid  # the session's own map object
    finally:
        s.worker.stop()


# ============================================================== C: the click ray
def _counting_traverse(monkeypatch) -> list[int]:
    counts: list[int] = []
    real = geometry._traverse

    def counted(a, b, *, max_steps):
        n = 0
        try:
            for cell in real(a, b, max_steps=max_steps):
                n += 1
                yield cell
        finally:  # also when the caller stops at the first block
            counts.append(n)

    monkeypatch.setattr(geometry, "_traverse", counted)
    return counts


def test_grazing_click_ray_terminates_within_the_map_extent(monkeypatch):
    g = load_map("random:30:0.1:1")
    counts = _counting_traverse(monkeypatch)
    # the ray from the report: it meets the floor 5e12 m away, after walking 5e12 cells unbounded
    assert ray_to_cell(g, (15, 12, 50), (1, 0, -1e-11), wall_height_m=2.0) is None
    low = ray_to_cell(g, (0.5, 12.5, 1.0), (1, 0, -1e-11), wall_height_m=2.0)  # within the walls: the first one
    row = g.occupancy[12]
    assert low == (int(np.argmax(row)), 12) and row.any()
    assert counts and max(counts) <= g.width + g.height + 5


@pytest.mark.parametrize("direction", [(0, 0, 0), (np.nan, 0, -1), (np.inf, 0, -1), (1e308, 1e308, -1e308), (1, 0)])
def test_a_ray_that_is_not_one_picks_nothing(direction):
    g = load_map("random:30:0.1:1")
    assert ray_to_cell(g, (15, 12, 50), direction, wall_height_m=2.0) is None
    assert geometry.ray_floor_point((15, 12, 50), direction) is None


def _slab(o, d, box_lo, box_hi):
    """``(t_in, t_out)`` of the ray through an axis-aligned box (``t >= 0``), or None (the oracle)."""
    t0, t1 = 0.0, math.inf
    for k in range(3):
        if d[k] == 0.0:
            if not box_lo[k] <= o[k] <= box_hi[k]:
                return None
            continue
        with np.errstate(over="ignore"):  # a denormal component: the slab is at infinity
            a, b = (box_lo[k] - o[k]) / d[k], (box_hi[k] - o[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return (t0, t1) if t0 <= t1 + 1e-9 else None


_GRID = load_map("random:12x9:0.25:3")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ox=st.floats(-30, 40), oy=st.floats(-30, 40), oz=st.floats(0.05, 60),
       dx=st.floats(-1, 1), dy=st.floats(-1, 1), dz=st.one_of(st.floats(-1, -1e-13), st.sampled_from([-1e-11, -1e-9])),
       wall=st.sampled_from([0.0, 0.5, 2.0]))
def test_random_rays_pick_the_first_block_they_enter_or_the_floor_and_always_end(ox, oy, oz, dx, dy, dz, wall):
    """Against a brute-force oracle (the ray against every block's box): the first block whose inside
    the ray crosses before the floor, else the floor cell. A ray that only touches a block's edge or
    corner may pick that block or pass it (both are right); the walk always ends."""
    g = _GRID
    o, d = np.array([ox, oy, oz]), np.array([dx, dy, dz])
    if not np.linalg.norm(d) > 0:
        return
    cell = ray_to_cell(g, o, d, wall_height_m=wall)
    u = d / np.linalg.norm(d)
    if abs(u[2]) < 1e-12:  # parallel to the floor, as the studio reads it: no pick
        assert cell is None
        return
    t_floor = -o[2] / u[2]
    r = g.resolution

    def box(x, y, pad):  # pad < 0: the block's inside only; > 0: the block and a hair around it
        return _slab(o, u, (x * r - pad, y * r - pad, -pad), ((x + 1) * r + pad, (y + 1) * r + pad, wall + pad))

    crossing = []
    if wall > 0:
        for y, x in np.argwhere(g.occupancy):
            b = box(int(x), int(y), -1e-9)
            if b is not None and b[0] <= t_floor and b[1] - b[0] > 1e-6:
                crossing.append(b[0])
    if cell is not None and wall > 0 and g.occupancy[cell[1], cell[0]]:
        b = box(*cell, 1e-9)
        assert b is not None and b[0] <= t_floor + 1e-9  # a block the ray meets
        assert not crossing or b[0] <= min(crossing) + 1e-6  # and none it crosses comes first
        return
    assert not crossing, (cell, min(crossing))  # the ray crossed a block: it may not pick the floor
    p = (o + t_floor * u)[:2]
    gx, gy = p / r
    near_line = min(abs(gx - round(gx)), abs(gy - round(gy))) < 1e-9
    inside = 0 <= gx < g.width and 0 <= gy < g.height
    if not near_line:
        assert cell == ((int(gx // 1), int(gy // 1)) if inside else None)


# ============================================================== D: parameters without a usable bound
_NUMBER_KINDS = ("float", "int", "pair")


def _params_classes():
    from tests.test_params import CLASSES

    return CLASSES


def test_every_number_parameter_has_a_finite_range():
    """Not only a sign: each number field has a lower and an upper bound (or names a field that
    has one), so no --set, --params or GUI value can ask for unbounded work."""
    open_ended = []
    for cls in _params_classes():
        specs = param_specs(cls)
        for name, s in specs.items():
            if s.kind not in _NUMBER_KINDS:
                continue
            for side, b in (("lo", s.lo), ("hi", s.hi)):
                if isinstance(b, str):  # names another field, itself bounded (checked there)
                    assert b in specs, (cls.__name__, name, b)
                    continue
                if b is None or not math.isfinite(float(b)):
                    open_ended.append(f"{cls.__name__}.{name} ({side})")
    assert open_ended == []


@pytest.mark.parametrize("argv,name", [
    (["plan", "tunnel:7", "--planner", "pipeline", "--set", "bspline.spacing_m=1e-6"], "BSplineParams.spacing_m"),
    (["plan", "tunnel:7", "--planner", "pipeline", "--set", "bspline.check_step_cells=1e-300"],
     "BSplineParams.check_step_cells"),
    (["plan", "random:100:0.1:1", "--robot-radius", "1e300"], "RobotParams.radius_m"),
    (["generate", "tunnel:1", "--set", "crosscut_spacing_m=1e-6", "--out", "x.yaml"], "TunnelParams.crosscut_spacing_m"),
    (["generate", "tunnel:1", "--set", "rubble_count=100000000", "--out", "x.yaml"], "TunnelParams.rubble_count"),
    (["generate", "tunnel:1", "--set", "equipment_count=100000000", "--out", "x.yaml"], "TunnelParams.equipment_count"),
    (["track", "random:30:0.1:1", "--set", "dwa.horizon_s=1e6"], "DwaParams.horizon_s"),
    (["track", "random:30:0.1:1", "--set", "dwa.check_step_m=1e-9"], "DwaParams.check_step_m"),
])
def test_each_listed_value_is_one_line_and_exit_2(argv, name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, *argv)
    assert rc == 2 and name in one_line(err)


def test_a_params_file_is_held_to_the_same_ranges(capsys, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("bspline:\n  spacing_m: 1.0e-6\n")
    rc, _, err = run(capsys, "plan", "tunnel:7", "--planner", "pipeline", "--params", f)
    assert rc == 2 and "BSplineParams.spacing_m must be in [0.0001, 1000]" in one_line(err)


@pytest.mark.parametrize("make,name", [
    (lambda: BSplineParams(spacing_m=1e-6), "BSplineParams.spacing_m"),
    (lambda: BSplineParams(check_step_cells=1e-300), "BSplineParams.check_step_cells"),
    (lambda: TunnelParams(crosscut_spacing_m=1e-6), "TunnelParams.crosscut_spacing_m"),
    (lambda: TunnelParams(rubble_count=10**8), "TunnelParams.rubble_count"),
    (lambda: TunnelParams(equipment_count=10**8), "TunnelParams.equipment_count"),
    (lambda: TunnelParams(length_m=10_000.0, crosscut_spacing_m=1.0 - 1e-9), "TunnelParams.crosscut_spacing_m"),
    (lambda: TunnelParams(length_m=20_000.0, crosscut_spacing_m=1.5), "TunnelParams.crosscut_spacing_m"),
    (lambda: DwaParams(horizon_s=1e6), "DwaParams.horizon_s"),
    (lambda: DwaParams(check_step_m=1e-9), "DwaParams.check_step_m"),
    (lambda: RobotParams(radius_m=1e300), "RobotParams.radius_m"),
    (lambda: QLearningParams(episodes=1_000_000, max_steps_per_episode=10_000), "QLearningParams.episodes"),
])
def test_the_core_refuses_each_listed_value_naming_the_parameter(make, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        make()


def test_the_bspline_check_can_never_be_coarsened_by_an_overflowing_count():
    """A step so fine that the sample count does not fit an integer used to wrap round to two
    samples per span (and the plan still said footprint_clear): now it is refused, naming the field."""
    ctrl = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [3.0, 1.0], [4.0, 0.0]])
    t = np.concatenate([np.zeros(4), [0.5], np.ones(4)])
    u, _ = _samples_per_span(ctrl, t, 0.01)
    assert len(u) > 100  # a real step gives many samples
    for step in (1e-300, 1e-30, 1e-9):
        with pytest.raises(ValueError, match=r"BSplineParams\.check_step_cells: .* more than the cap"):
            _samples_per_span(ctrl, t, step)


def test_the_curves_sample_count_is_capped_naming_spacing_m():
    g = GridMap(np.zeros((20, 3000), bool), resolution=0.1)
    pts = np.array([[1.0, 1.0], [100.0, 1.0], [200.0, 1.2], [299.0, 1.0]])
    with pytest.raises(ValueError, match=r"BSplineParams\.spacing_m = 0\.0001 m gives .* samples"):
        smooth_bspline(pts, g, params=BSplineParams(spacing_m=1e-4, robot_radius_m=0.0, margin_m=0.0), units="m")


def test_the_dwa_refuses_a_decision_with_too_many_rollout_points():
    ok = DwaParams()
    assert rollout_points(params=ok, robot=RobotParams()) < MAX_ROLLOUT_POINTS
    check_rollout_budget(params=ok, robot=RobotParams())
    big = DwaParams(horizon_s=10.0, dt_s=0.001, n_v=100, n_omega=100)
    with pytest.raises(ValueError, match=r"DwaParams: .* check points per decision, more than the cap"):
        check_rollout_budget(params=big, robot=RobotParams())
    from spraypath.core.control.tracker import DwaTracker

    with pytest.raises(ValueError, match="check points per decision"):
        DwaTracker(np.array([[0.0, 0.0], [1.0, 0.0]]), params=big)


@pytest.mark.parametrize("argv,what", [
    (["--set", "sim.timeout_s=86400", "--set", "dwa.dt_s=0.01"], "SimParams.timeout_s: 86400 s of simulated time"),
    (["--set", "sim.timeout_s=600", "--set", "dwa.dt_s=0.001"], "DwaParams.dt_s = 0.001 s: up to 600,000"),
])
def test_a_simulation_that_could_not_finish_is_refused_before_it_starts(argv, what, capsys):
    rc, _, err = run(capsys, "track", "random:30:0.1:1", *argv)
    last = err.strip().splitlines()[-1]  # after a first run's "compiled the numba kernels" note
    assert rc == 2 and what in last and "more than the cap" in last and "Traceback" not in err


def test_tunnel_features_cost_their_own_cells_not_the_whole_map():
    """Many heaps and machines on a long roadway finish (each is drawn on its own box of cells),
    and the map is the one the whole-map drawing gave (the generator's own tests pin the default)."""
    g = tunnel_map(3, length_m=400.0, rubble_count=2000, equipment_count=200)
    assert g.meta["tunnel"]["rubble_heaps"] > 1000 and len(g.meta["tunnel"]["equipment_boxes_m"]) > 50


def test_the_gui_tolerance_lets_no_negative_seed_through():
    import viser

    from spraypath.studio.guard import check_gui_value

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        seed = server.gui.add_number("Seed", 1, min=0, max=2**31 - 1, step=1)
        assert check_gui_value(seed, {"value": -1}) is not None
        assert check_gui_value(seed, {"value": 0}) is None and check_gui_value(seed, {"value": 2**31 - 1}) is None
        assert check_gui_value(seed, {"value": 2**31}) is not None
        frac = server.gui.add_slider("Density", min=0.0, max=0.6, step=0.01, initial_value=0.1)
        assert check_gui_value(frac, {"value": 0.6 + 1e-13}) is None  # a slider's rounding still passes
        assert check_gui_value(frac, {"value": -0.01}) is not None
        wide = server.gui.add_number("Wide", 5.0, min=0.0, max=1e12, step=0.5)
        assert check_gui_value(wide, {"value": -1.0}) is not None  # the max no longer widens the min's slack
    finally:
        server.stop()


def test_every_params_field_reports_its_bounds_reason_where_it_has_one():
    described = [s.describe() for cls in _params_classes() for s in param_specs(cls).values() if s.why]
    assert len(described) > 50 and all("(bounds: " in d for d in described)
