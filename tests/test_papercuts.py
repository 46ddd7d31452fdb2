"""Papercuts a new user hits: advice worded for the entry point that gives it, options the advice
names that the command takes, messages that say what is wrong where it is wrong."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from spraypath.core.io import MapLoadWarning, load_map
from spraypath.studio.cli import main


def slam_yaml(folder):
    """A SLAM-style ROS map: unknown space is grey 205, which free_thresh 0.25 reads as free."""
    from PIL import Image

    px = np.full((40, 60), 205, np.uint8)
    px[10:30, 10:50] = 254
    px[10, 10:50] = px[29, 10:50] = 0
    Image.fromarray(px).save(folder / "slam.pgm")
    (folder / "slam.yaml").write_text("image: slam.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                      "occupied_thresh: 0.65\nfree_thresh: 0.25\n")
    return folder / "slam.yaml"


# ------------------------------------------------------------------ advice worded for its entry point
def test_python_callers_are_told_the_keyword_not_a_cli_flag(tmp_path):
    with pytest.warns(MapLoadWarning) as rec:
        g = load_map(slam_yaml(tmp_path))
    (w,) = [r.message for r in rec if isinstance(r.message, MapLoadWarning)]
    text = str(w)
    assert "reads them as FREE" in text and "unknown_value=205" in text and "--unknown-value" not in text
    assert w.fix == {"keyword": "unknown_value", "value": 205, "effect": "to read them as unknown"}
    # the map keeps the fact and its fix apart, for each entry point to word
    assert g.meta["warnings"] == [w.fact] and g.meta["warning_fixes"] == [w.fix]
    assert "pass" not in w.fact
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the advice works: no warning with the keyword
        assert load_map(tmp_path / "slam.yaml", unknown_value=205).has_unknown


@pytest.mark.parametrize("command", [["plan"], ["convert"]])
def test_cli_users_are_told_the_flag_and_the_command_takes_it(tmp_path, capsys, command):
    path = slam_yaml(tmp_path)
    extra = [str(tmp_path / "o.npz")] if command == ["convert"] else ["--start", "15,15", "--goal", "45,15"]
    main(command + [str(path)] + extra)
    err = capsys.readouterr().err
    (line,) = [x for x in err.splitlines() if "warning:" in x]
    assert line.startswith(f"spraypath {command[0]}: warning: slam.yaml: ")
    assert line.endswith("; pass --unknown-value 205 to read them as unknown") and "unknown_value=" not in line
    # and the flag it names is accepted, and silences it
    rc = main(command + [str(path), "--unknown-value", "205"] + extra)
    err = capsys.readouterr().err
    assert "warning:" not in err and "unrecognized arguments" not in err
    if command == ["convert"]:
        assert rc == 0 and load_map(tmp_path / "o.npz").has_unknown


def test_studio_takes_unknown_value_and_words_its_warning_for_the_cli(tmp_path, capsys):
    path = slam_yaml(tmp_path)
    blocked = tmp_path / "file"
    blocked.write_text("x")  # an unwritable workspace: the studio stops right after reading its map
    argv = ["studio", str(path), "--workspace", str(blocked / "sub")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "spraypath studio: warning: slam.yaml: " in err and "pass --unknown-value 205 to read them as unknown" in err
    assert main(argv + ["--unknown-value", "205"]) == 2
    err = capsys.readouterr().err
    assert "warning:" not in err and "unrecognized arguments" not in err and "workspace" in err
    assert main(argv + ["--unknown-value", "300"]) == 2
    assert "--unknown-value must be a pixel value 0..255, got '300'" in capsys.readouterr().err


# ------------------------------------------------------------------ the no-path message says where and what
def _plan(occ, start, goal, **kw):
    from spraypath.core.grid import GridMap
    from spraypath.core.safety.profile import plan_with_profile

    return plan_with_profile(GridMap(occ, resolution=1.0, **kw), start, goal)


def test_a_start_the_robot_cannot_leave_is_named_with_numbers_that_do_not_contradict():
    # the paper's 1 m grid, radius 0.40 m: a move needs more than half a cell of clearance; the
    # start (3, 3) sits between obstacle columns x = 2 and x = 4, 0.50 m from each
    occ = np.zeros((20, 20), bool)
    occ[2:5, 4] = occ[2:5, 2] = True
    r = _plan(occ, (3, 3), (15, 15))
    assert not r.success
    assert r.reason.startswith("no path for a robot of radius 0.40 m: the start (3.50, 3.50) m is 0.50 m from an "
                               "obstacle; the robot needs more than 0.50 m")
    assert "0.50 m, the robot needs 0.50 m" not in r.reason and "4.00 m" not in r.reason
    # the way out of the pocket is a 1-cell gap: 1.00 m across, obstacle edge to obstacle edge
    assert "narrows to a 1.00 m gap at (3.50, " in r.reason


def test_a_gap_is_measured_across_and_a_single_obstacle_is_not_a_gap():
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True
    occ[9, 10] = False  # a 1-cell door in a wall: 1.00 m wide
    r = _plan(occ, (3, 3), (15, 15))
    assert "narrows to a 1.00 m gap at (10.50, 9.50) m (clearance 0.50 m, the robot needs more than 0.50 m)" in r.reason
    occ[8:11, 10] = False  # a 3-cell door: 3.00 m, wide enough
    assert _plan(occ, (3, 3), (15, 15)).success


def test_the_gap_width_is_exact_on_a_fine_grid():
    from spraypath.core.grid import GridMap
    from spraypath.core.safety.profile import plan_with_profile

    occ = np.zeros((60, 60), bool)
    occ[:, 30] = True
    occ[27:33, 30] = False  # 6 cells of 5 cm
    r = plan_with_profile(GridMap(occ, resolution=0.05), (10, 30), (50, 30))
    assert "a 0.30 m gap at (1.5" in r.reason and "(clearance 0.12 m, the robot needs 0.40 m)" in r.reason


# ------------------------------------------------------------------ maps without a scale
def movingai(folder, rows):
    f = folder / "bench.map"
    f.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
    return f


def test_a_map_without_a_scale_says_1_m_per_cell_was_assumed_and_resolution_sets_it(tmp_path, capsys):
    rows = ["." * 20] * 20
    rows = [row[:10] + ("@" if y != 9 else ".") + row[11:] for y, row in enumerate(rows)]  # a wall with a 1-cell door
    f = movingai(tmp_path, rows)
    g = load_map(f)
    assert g.resolution == 1.0 and g.meta["resolution_assumed"] is True
    assert main(["plan", str(f), "--start", "3,3", "--goal", "15,15"]) == 1
    cap = capsys.readouterr()
    assert "1 m/cell (assumed: the map stores no scale)" in cap.out
    (line,) = [x for x in cap.err.splitlines() if x.startswith("no path: ")]
    assert "(the map stores no scale: 1 m/cell was assumed)" in line
    assert "--resolution M" in line and "--safety paper" in line
    # the paper's grid-cell safety does not need the scale
    assert main(["plan", str(f), "--start", "3,3", "--goal", "15,15", "--safety", "paper"]) == 0
    capsys.readouterr()
    # its real scale: 5 m per cell makes the door 5 m wide
    assert main(["plan", str(f), "--start", "3,3", "--goal", "15,15", "--resolution", "5"]) == 0
    cap = capsys.readouterr()
    assert "5 m/cell" in cap.out and "assumed" not in cap.out + cap.err
    g5 = load_map(f, resolution=5.0)
    assert g5.resolution == 5.0 and "resolution_assumed" not in g5.meta


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "inf", "abc"])
def test_resolution_is_validated(tmp_path, capsys, bad):
    f = movingai(tmp_path, ["...", "..."])
    assert main(["plan", str(f), "--start", "0,0", "--goal", "2,1", "--resolution", bad]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resolution must be a number of metres per cell > 0" in err


def test_resolution_is_refused_for_maps_that_store_their_own(tmp_path, capsys):
    from spraypath.core.io import MapFormatError

    yaml_path = slam_yaml(tmp_path)
    with pytest.raises(MapFormatError, match="stores its own scale"):
        load_map(yaml_path, resolution=0.1)
    with pytest.raises(MapFormatError, match="RESOLUTION field"):
        load_map("random:10:0.1:1", resolution=0.1)
    with pytest.raises(MapFormatError, match="finite number > 0"):
        load_map(movingai(tmp_path, ["..."]), resolution=float("nan"))
    # a plain image has no scale: the option gives it one
    from PIL import Image

    Image.fromarray(np.full((4, 6), 255, np.uint8)).save(tmp_path / "plain.png")
    assert load_map(tmp_path / "plain.png").meta["resolution_assumed"] is True
    assert load_map(tmp_path / "plain.png", resolution=0.2).resolution == 0.2


# ------------------------------------------------------------------ experiments: internal errors are exit 1
def _fake_records(n=10, success=True):
    rec = {"condition": "nominal", "seed": 1, "map": "tunnel", "map_spec": "tunnel:1", "variant": "baseline",
           "success": success, "collisions": 0, "min_clearance_m": 0.44, "oscillation": 0.15, "experiment": "robustness",
           "planned": True, "plan_source": "adaptive", "path_length_m": 45.4, "reason": "goal",
           "min_clearance_static_m": 0.44, "min_clearance_moving_m": 0.69, "time_to_goal_s": 31.7,
           "sim_duration_s": 31.7, "distance_m": 41.2, "path_error_mean_m": 0.05, "path_error_p95_m": 0.22,
           "path_error_max_m": 0.4, "reversals": 6, "oscillating": False, "replans": 1, "stuck_events": 0,
           "recovered_events": 0, "sensed_cells": 19, "misplaced_cells": 0, "pedestrians": 0, "steps": 317,
           "run_time_s": 2.4, "at_fault": 0, "contacts_static": 0, "contacts_mover": 0, "struck_while_stopped": 0,
           "struck_standing": 0, "struck_braking": 0, "filter_stops": 0, "small_obstacles": 0, "beta": 1.0,
           "turn_deviation_m": 0.0, "low_confidence": False, "estimate_error_mean_m": None,
           "estimate_error_max_m": None, "bound_exceeded_steps": 0, "dwa_step_median_time_s": 0.0008}
    for th in (0.3, 0.5, 0.7):  # the oscillation sweep's columns (core.experiments.robustness.OSC_THRESHOLDS)
        rec.update({f"reversals_{th}": 6, f"oscillation_{th}": 0.15, f"oscillating_{th}": False})
    return [dict(rec, seed=i + 1) for i in range(n)]


ROBUST = ["experiment", "robustness", "--seeds", "10", "--conditions", "nominal", "--maps", "tunnel", "--dwa",
          "baseline", "--no-pipeline", "--no-progress"]


def test_a_failing_plot_is_an_internal_error_not_bad_input(tmp_path, capsys, monkeypatch):
    import spraypath.core.experiments.robustness_report as report
    import spraypath.core.experiments.sweep as sweep

    monkeypatch.setattr(sweep, "run_sweep", lambda tasks, **kw: _fake_records())

    def broken_plots(*a, **k):
        raise ValueError("'yerr' must not contain negative values")

    monkeypatch.setattr(report, "_plots", broken_plots)
    rc = main(ROBUST + ["--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1
    assert err.startswith("spraypath experiment: internal error: writing the robustness report failed: ValueError: "
                          "'yerr' must not contain negative values; rerun with --debug")
    # bad input still exits 2, before any work
    assert main(["experiment", "robustness", "--conditions", "sunny", "--out", str(tmp_path / "r")]) == 2
    assert "spraypath experiment: error: --conditions 'sunny'" in capsys.readouterr().err


def test_every_run_succeeding_plots_its_interval(tmp_path, capsys, monkeypatch):
    pytest.importorskip("matplotlib")
    import spraypath.core.experiments.sweep as sweep

    monkeypatch.setattr(sweep, "run_sweep", lambda tasks, **kw: _fake_records(10, success=True))
    assert main(ROBUST + ["--out", str(tmp_path / "r")]) == 0, capsys.readouterr().err
    assert list((tmp_path / "r").glob("*.png"))


def test_wilson_interval_brackets_p_exactly_within_0_1_for_every_count():
    from spraypath.core.control.tracking_metrics import wilson_interval

    for n in range(1, 201):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            p = k / n
            assert 0.0 <= lo <= p <= hi <= 1.0, (k, n, lo, hi)
            assert p - lo >= 0.0 and hi - p >= 0.0  # what an error bar is built from
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


# ------------------------------------------------------------------ where the Nav2 maps come from
def test_shared_maps_are_looked_for_beside_a_clone_only(tmp_path, monkeypatch):
    import spraypath.core.experiments.robustness as rob

    site = tmp_path / "lib" / "python3.11" / "site-packages"  # an installed package: nothing of ours beside it
    (site / "core").mkdir(parents=True)
    assert rob._shared_ros_maps(site) is None
    clone = tmp_path / "spraypath"
    (clone / "core").mkdir(parents=True)
    (clone / "pyproject.toml").write_text("[project]\n")
    assert rob._shared_ros_maps(clone) == tmp_path / "shared" / "benchmarks" / "ros_maps"
    monkeypatch.setattr(rob, "ROS_MAPS_DIR", None)
    usable, notes = rob.available_maps(("tunnel", "depot"))
    assert usable == ("tunnel", "depot") and notes == []  # the bundled copy, without a bogus path
    monkeypatch.setattr(rob, "ROS_MAPS_DIR", tmp_path / "shared" / "benchmarks" / "ros_maps")
    usable, notes = rob.available_maps(("depot",))
    assert usable == ("depot",) and notes == [f"depot: {tmp_path}/shared/benchmarks/ros_maps/depot.yaml not found; "
                                              "using the bundled copy"]
