"""The ``robot`` safety profile: footprint-aware planning in metres, checked by exact geometry.

Oracles: brute-force distance from a point to every obstacle square, the DWA's own exact clearance
field (an independent implementation: a lattice EDT with feature transform), and hand-computed
rotated frames.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spraypath.core import GridMap, load_map
from spraypath.core.clearance import footprint_radius_cells, square_clearance_cells
from spraypath.core.control import clearance_field
from spraypath.core.errors import FootprintBlocked, GoalFootprintBlocked, StartBlocked
from spraypath.core.robot import RobotParams
from spraypath.core.safety import PipelineParams, run_pipeline
from spraypath.core.safety.bspline import polyline_clearance_m
from spraypath.core.safety.profile import SafetyParams, default_endpoints, plan_with_profile, safety_model


def brute_square_clearance(occ: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(occ)
    h, w = occ.shape
    if len(xs) == 0:
        return np.full((h, w), np.inf)
    Y, X = np.mgrid[0:h, 0:w]
    dx = np.maximum(np.abs(X[..., None] - xs) - 0.5, 0.0)
    dy = np.maximum(np.abs(Y[..., None] - ys) - 0.5, 0.0)
    return np.sqrt(dx**2 + dy**2).min(axis=-1)


def dense(points: np.ndarray, step: float) -> np.ndarray:
    """The polyline through ``points`` sampled at most ``step`` apart (ends kept)."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / step)))
        t = np.linspace(0, 1, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


@st.composite
def metric_maps(draw):
    h = draw(st.integers(12, 40))
    w = draw(st.integers(12, 40))
    res = draw(st.sampled_from([0.05, 0.1, 0.2]))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    occ = np.zeros((h, w), bool)
    for _ in range(draw(st.integers(0, 8))):  # rectangles: wall-like obstacles
        x0, y0 = rng.integers(0, w), rng.integers(0, h)
        occ[y0 : y0 + rng.integers(1, 6), x0 : x0 + rng.integers(1, 6)] = True
    occ |= rng.random((h, w)) < draw(st.sampled_from([0.0, 0.02, 0.05]))
    radius = draw(st.sampled_from([0.1, 0.15, 0.2, 0.25, 0.3, 0.4]))
    return GridMap(occ, resolution=res), radius, rng


# --------------------------------------------------------------------------- the clearance field
@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 25), w=st.integers(1, 25), p=st.floats(0, 0.4), seed=st.integers(0, 10_000))
def test_square_clearance_equals_brute_force(h, w, p, seed):
    occ = np.random.default_rng(seed).random((h, w)) < p
    got = square_clearance_cells(occ)
    want = brute_square_clearance(occ)
    assert np.array_equal(np.isinf(got), np.isinf(want))
    fin = np.isfinite(want)
    assert np.allclose(got[fin], want[fin], atol=1e-9)


def test_square_clearance_matches_clearance_at_on_a_real_map(ros_maps_dir):
    g = load_map(ros_maps_dir / "tb3_sandbox.yaml").resolve_unknown()
    rng = np.random.default_rng(0)
    cells = np.stack([rng.integers(0, g.width, 500), rng.integers(0, g.height, 500)], axis=1)
    assert np.allclose(g.square_clearance_m[cells[:, 1], cells[:, 0]], g.clearance_at(g.cell_to_grid_m(cells)), atol=1e-9)


def test_footprint_threshold_is_the_radius_on_metric_maps_and_safe_below_half_a_cell():
    assert footprint_radius_cells(0.4, 0.05) == pytest.approx(8.0)
    assert footprint_radius_cells(0.4, 0.2) == pytest.approx(2.0)
    # below half a cell a knight move could pass an obstacle corner closer than r: the threshold
    # rises just above 0.5 cells
    assert 0.5 < footprint_radius_cells(0.4, 1.0) < 0.5 + 1e-6


# --------------------------------------------------------------------------- planning in C-space
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(metric_maps(), st.sampled_from(["traditional", "adaptive", "fixed16"]))
def test_every_robot_profile_path_keeps_the_radius_along_its_polyline(case, planner):
    g, radius, rng = case
    robot = RobotParams(radius_m=radius)
    model = safety_model(g, robot=robot)
    free = np.argwhere(~model.search_grid.occupancy)
    if len(free) < 2:
        return
    a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
    s, t = (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))
    r = plan_with_profile(g, s, t, planner=planner, robot=robot)
    if not r.success:
        # then no 8-connected path exists in the configuration space (scipy's oracle)
        from scipy import ndimage

        lab, _ = ndimage.label(~model.search_grid.occupancy)
        assert planner != "traditional" or lab[s[1], s[0]] != lab[t[1], t[0]]
        return
    nodes = g.square_clearance_m[r.path_cells[:, 1], r.path_cells[:, 0]]
    assert nodes.min() >= radius - 1e-9
    if len(r.path_m) >= 2:
        assert polyline_clearance_m(g, r.path_m).min() >= radius - 1e-9  # exact, edges included
        field = clearance_field(g)  # an independent exact implementation (the DWA's)
        assert field.at(dense(r.path_m, 0.25 * g.resolution)).min() >= radius - 1e-9


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(metric_maps())
def test_pipeline_curve_keeps_the_radius_and_footprint_clear_agrees(case):
    g, radius, rng = case
    robot = RobotParams(radius_m=radius, margin_m=0.1)
    model = safety_model(g, robot=robot)
    free = np.argwhere(~model.search_grid.occupancy)
    if len(free) < 2:
        return
    a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
    res = run_pipeline(g, (int(a[1]), int(a[0])), (int(b[1]), int(b[0])), params=PipelineParams(robot=robot))
    if not res.success:
        return
    nodes = g.square_clearance_m[res.final_path_cells[:, 1], res.final_path_cells[:, 0]]
    assert nodes.min() >= radius - 1e-9
    curve = res.smoothed_m
    independent = float(g.clearance_at(dense(curve, 0.05 * g.resolution)).min())  # KD-tree, exact per point
    assert independent >= radius - 1e-6
    assert clearance_field(g).at(dense(curve, 0.05 * g.resolution)).min() >= min(radius, independent) - 1e-6
    # footprint_clear is sound (never True when the disc touches) and, away from the limit, complete
    if res.safety["footprint_clear"]:
        assert independent >= radius - 1e-6
    # it is conservative by at most the chords' sagitta kappa_max L^2 / 8 (the curve between samples)
    chord = np.hypot(*np.diff(curve, axis=0).T).max() if len(curve) > 1 else 0.0
    sag = res.smooth.max_curvature_1pm * chord**2 / 8.0 if math.isfinite(res.smooth.max_curvature_1pm) else math.inf
    if independent >= radius + sag + 1e-6:
        assert res.safety["footprint_clear"]
    assert res.safety["smoothed_min_clearance_m"] == pytest.approx(independent, abs=0.06 * g.resolution)
    assert res.metrics.unsafe_nodes == int((nodes < robot.bound_m - 1e-9).sum())


@pytest.mark.parametrize("name", ["depot.yaml", "tb3_sandbox.yaml", "warehouse.yaml"])
def test_real_slam_maps_robot_profile(ros_maps_dir, name):
    g = load_map(ros_maps_dir / name)
    robot = RobotParams()
    s, t = default_endpoints(g, robot=robot)
    for c in (s, t):
        assert g.known_free[c[1], c[0]] and g.square_clearance_m[c[1], c[0]] >= robot.radius_m
        assert 0 < c[0] < g.width - 1 and 0 < c[1] < g.height - 1
    res = run_pipeline(g, s, t)
    assert res.success, res.reason
    cells = res.final_path_cells
    assert not g.unknown[cells[:, 1], cells[:, 0]].any()  # never through unknown space
    assert g.square_clearance_m[cells[:, 1], cells[:, 0]].min() >= robot.radius_m - 1e-9
    assert clearance_field(g.resolve_unknown()).at(dense(res.smoothed_m, 0.01)).min() >= robot.radius_m - 1e-6
    d = json.loads(json.dumps(res.to_dict()))
    assert d["safety"] == "robot" and d["robot"] == {"radius_m": 0.4, "margin_m": 0.1}
    assert d["footprint_clear"] is True and d["smoothed_min_clearance_m"] >= 0.4 - 1e-6
    assert d["metrics"]["min_clearance_m"] >= 0.4 - 1e-9


def test_paper_profile_is_the_paper_cells_and_differs_on_a_5cm_map(ros_maps_dir):
    g = load_map(ros_maps_dir / "depot.yaml")
    s, t = default_endpoints(g)
    paper = run_pipeline(g, s, t, params=PipelineParams(safety=SafetyParams(profile="paper")))
    robot = run_pipeline(g, s, t)
    assert paper.success and robot.success
    # the paper's 1-2 cell thresholds are 5-10 cm here: its path runs far closer to the walls
    assert paper.metrics.min_clearance_m < 0.4 <= robot.metrics.min_clearance_m


# --------------------------------------------------------------------------- errors with numbers
def test_footprint_blocked_goal_names_cell_metres_and_radius():
    occ = np.zeros((20, 40), bool)
    occ[:, 30:] = True
    g = GridMap(occ, resolution=0.05, origin=(1.0, 2.0))
    with pytest.raises(GoalFootprintBlocked) as info:
        plan_with_profile(g, (5, 10), (29, 10))
    msg = str(info.value)
    assert msg == "goal (29, 10) at (2.48, 2.52) m is 0.03 m from a wall; the robot needs 0.40 m (robot.radius_m = 0.40; --robot-radius on the command line)"
    assert isinstance(info.value, FootprintBlocked) and isinstance(info.value, ValueError)


def test_no_path_for_the_robot_says_where_a_point_robot_would_pass():
    occ = np.zeros((60, 60), bool)
    occ[:, 30] = True
    occ[27:33, 30] = False  # a 6-cell = 0.30 m gap in a wall, at x = 30
    g = GridMap(occ, resolution=0.05)
    r = plan_with_profile(g, (10, 30), (50, 30))
    assert not r.success
    assert r.reason.startswith("no path for a robot of radius 0.40 m; a point robot would pass")
    assert "0.30 m gap at (1.5" in r.reason
    ok = plan_with_profile(g, (10, 30), (50, 30), robot=RobotParams(radius_m=0.1))
    assert ok.success


def test_start_in_unknown_space_is_refused_unless_unknown_is_free():
    occ = np.zeros((30, 30), bool)
    unk = np.zeros((30, 30), bool)
    unk[:, 15:] = True
    g = GridMap(occ, resolution=0.05, unknown=unk)
    with pytest.raises(StartBlocked, match="unknown"):
        plan_with_profile(g, (25, 15), (5, 15), robot=RobotParams(radius_m=0.1))
    r = plan_with_profile(g, (25, 15), (5, 15), robot=RobotParams(radius_m=0.1), safety=SafetyParams(unknown="free"))
    assert r.success


# --------------------------------------------------------------------------- the map frame with yaw
def test_rotated_frame_against_hand_computed_poses():
    yaw = math.radians(30.0)
    g = GridMap(np.zeros((10, 20), bool), resolution=0.5, origin=(2.0, 3.0), yaw_rad=yaw)
    # cell (3, 1): grid-frame centre (2 + 1.75, 3 + 0.75); rotate (1.75, 0.75) by 30 deg about the origin
    c, s = math.cos(yaw), math.sin(yaw)
    want = (2.0 + c * 1.75 - s * 0.75, 3.0 + s * 1.75 + c * 0.75)
    got = g.to_map_frame(g.cell_to_grid_m((3, 1)))
    assert got == pytest.approx(want)
    assert tuple(g.map_to_cell(want)) == (3, 1)
    assert g.yaw_to_map_frame(0.0) == pytest.approx(yaw)


def test_plan_and_track_json_are_in_the_rotated_map_frame(tmp_path):
    from spraypath.core.io import save_map
    from spraypath.studio.cli import main

    yaw = 0.7
    base = load_map("tunnel:7")
    g = GridMap(base.occupancy, resolution=base.resolution, origin=(-3.0, 4.0), meta=base.meta, yaw_rad=yaw)
    path = tmp_path / "rot.yaml"
    save_map(g, path)
    out = tmp_path / "p.json"
    assert main(["plan", str(path), "--planner", "pipeline", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["frame"]["origin"] == pytest.approx([-3.0, 4.0, yaw])
    cells = np.asarray(d["cells"])
    c, s = math.cos(yaw), math.sin(yaw)
    local = (cells + 0.5) * g.resolution  # grid frame, relative to the origin
    want = np.stack([-3.0 + c * local[:, 0] - s * local[:, 1], 4.0 + s * local[:, 0] + c * local[:, 1]], axis=1)
    assert np.allclose(d["points_m"], want)
    assert np.allclose(d["smoothed_m"][0], want[0]) and np.allclose(d["smoothed_m"][-1], want[-1])


# --------------------------------------------------------------------------- CLI parameters
def test_cli_set_and_params_file_reach_the_stages(tmp_path, capsys):
    from spraypath.studio.cli import main

    pf = tmp_path / "p.yaml"
    pf.write_text("robot:\n  margin_m: 0.2\nqlearning:\n  episodes: 300\n")
    out = tmp_path / "o.json"
    rc = main(["plan", "tunnel:7", "--planner", "pipeline", "--params", str(pf), "--set", "robot.radius_m=0.45",
               "--out", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["robot"] == {"radius_m": 0.45, "margin_m": 0.2}
    assert d["params"]["qlearning"]["episodes"] == 300
    assert d["metrics"]["min_clearance_m"] >= 0.45


@pytest.mark.parametrize("argv,needle", [
    (["--set", "robot.radius_m=abc"], "--set robot.radius_m must be a number, got 'abc'"),
    (["--set", "robot.radius_m=-1"], "radius_m must be in"),
    (["--set", "nosuch.x=1"], "unknown parameter section 'nosuch'"),
    (["--set", "robot.nosuch=1"], "unknown parameter robot.nosuch"),
    (["--set", "radius"], "--set expects SECTION.FIELD=VALUE"),
    (["--robot-radius", "nan"], "radius_m must be finite"),
    (["--corner-cut"], "--corner-cut needs --safety paper"),
])
def test_cli_bad_parameters_are_one_line_and_exit_2(capsys, argv, needle):
    from spraypath.studio.cli import main

    rc = main(["plan", "tunnel:7", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_cli_alias_bomb_params_file_is_refused(tmp_path, capsys):
    from spraypath.studio.cli import main

    pf = tmp_path / "bomb.yaml"
    pf.write_text('a: &a ["x","x"]\nb: &b [*a,*a]\nc: [*b,*b]\n')
    assert main(["plan", "tunnel:7", "--params", str(pf)]) == 2
    assert "are not accepted" in capsys.readouterr().err  # the anchor is refused before any alias expands


def test_cli_warns_when_slam_grey_reads_as_free_and_flag_reads_it_unknown(ros_maps_dir, capsys, tmp_path):
    from spraypath.studio.cli import main

    depot = str(ros_maps_dir / "depot.yaml")
    assert main(["plan", depot, "--out", str(tmp_path / "a.json")]) == 0
    err = capsys.readouterr().err
    assert err.count("205") >= 1 and "reads them as FREE" in err and "--unknown-value 205" in err
    assert main(["plan", depot, "--unknown-value", "205", "--out", str(tmp_path / "b.json")]) == 0
    assert "reads them as FREE" not in capsys.readouterr().err
    g = load_map(depot, unknown_value=205)
    assert g.has_unknown and g.unknown_fraction > 0.04


def test_cli_list_params_names_every_section(capsys):
    from spraypath.studio.cli import main

    assert main(["track", "tunnel:7", "--list-params"]) == 0
    out = capsys.readouterr().out
    for sec in ("robot", "safety", "qlearning", "bspline", "dwa", "sim", "scenario"):
        assert f"[{sec}]" in out
    assert "robot.radius_m = 0.4  [m]" in out


def test_cli_list_params_and_set_read_the_field_metadata(capsys):
    """--list-params prints each field's unit, range and source from core.params metadata; --set
    parses by the field's kind (a pair as 'low,high') and the dataclass's validator judges it."""
    from spraypath.core.params import param_specs
    from spraypath.studio.cli import main
    from spraypath.studio.commands._params import _classes

    assert main(["track", "tunnel:7", "--list-params"]) == 0
    out = capsys.readouterr().out
    for sec, cls in _classes().items():
        for name, spec in param_specs(cls).items():
            if spec.kind == "nested":
                continue
            line = next(ln for ln in out.splitlines() if ln.strip().startswith(f"{sec}.{name} = "))
            assert f"source: {spec.source}" in line and (spec.range_text in line)
    assert "robot.radius_m = 0.4  [m] in (0, 50] (bounds: the studio's largest robot;" in out
    rc = main(["track", "tunnel:7", "--set", "scenario.static_fraction=0.7,0.4"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "ScenarioParams.static_fraction must have min <= max" in err[0]


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), p=st.floats(0, 0.3), seed=st.integers(0, 10_000))
def test_node_clearance_equals_the_edt_at_the_nodes(h, w, p, seed):
    """Both searches (square rings; the annulus the exact square field allows) give scipy's EDT."""
    from scipy import ndimage

    from spraypath.core.clearance import node_clearance_cells, square_clearance_cells

    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < p
    cells = np.stack([rng.integers(0, w, 15), rng.integers(0, h, 15)], axis=1)
    edt = np.full((h, w), np.inf) if not occ.any() else ndimage.distance_transform_edt(~occ)
    want = edt[cells[:, 1], cells[:, 0]]
    assert np.array_equal(node_clearance_cells(occ, cells), want)
    assert np.array_equal(node_clearance_cells(occ, cells, square_field=square_clearance_cells(occ)), want)


@pytest.mark.parametrize("name", ["tb3_sandbox.yaml", "warehouse.yaml"])
def test_node_clearance_annulus_equals_the_edt_on_slam_maps(ros_maps_dir, name):
    """Every free cell of a real SLAM map (5 cm / 3 cm cells, long clearances): the annulus search
    equals scipy's EDT."""
    from scipy import ndimage

    from spraypath.core.clearance import node_clearance_cells

    g = load_map(ros_maps_dir / name).resolve_unknown()
    occ = g.occupancy
    free = np.argwhere(~occ)[:, ::-1]
    cells = free[np.random.default_rng(0).choice(len(free), 4000, replace=False)]
    edt = ndimage.distance_transform_edt(~occ)
    got = node_clearance_cells(occ, cells, square_field=g.square_clearance_cells)
    assert np.array_equal(got, edt[cells[:, 1], cells[:, 0]])


@pytest.mark.parametrize("name", ["tb3_sandbox.yaml", "depot.yaml"])
def test_track_default_endpoints_are_joined_for_the_tracker(ros_maps_dir, tmp_path, name):
    """A SLAM map without start/goal: ``track`` picks them where its own planner (the map inflated
    by radius + the DWA's safety margin) joins them, and the robot gets there. (It used to pick
    them with the plan command's footprint, which on tb3_sandbox the tracker could not join.)"""
    from spraypath.studio.cli import main

    out = tmp_path / "t.json"
    assert main(["track", str(ros_maps_dir / name), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["metrics"]["success"] and d["metrics"]["reason"] == "goal"
    assert d["metrics"]["collisions"] == 0
