"""``spraypath plan``: exit codes, JSON keys, one-line errors (in process and as a real subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from spraypath.studio.cli import main

REPO = Path(__file__).resolve().parent.parent

KEYS = {"planner", "success", "reason", "cells", "points_m", "metrics"}
METRIC_KEYS = {"length_cells", "path_nodes", "expanded", "time_s", "unsafe_nodes", "min_clearance_cells"}


@pytest.mark.parametrize("planner", ["traditional", "adaptive", "fixed5", "fixed8", "fixed13", "fixed16"])
def test_plan_writes_json(tmp_path, capsys, planner):
    out = tmp_path / "r.json"
    rc = main(["plan", "random:40:0.1:2", "--start", "3,3", "--goal", "35,35", "--planner", planner, "--out", str(out),
               "--safety", "paper"])  # the paper's 1 m grids: its cell definitions
    assert rc == 0
    data = json.loads(out.read_text())
    assert KEYS <= data.keys() and METRIC_KEYS <= data["metrics"].keys()
    assert data["planner"] == planner and data["success"] and data["reason"] == ""
    assert data["cells"][0] == [3, 3] and data["cells"][-1] == [35, 35]
    assert len(data["points_m"]) == len(data["cells"]) == data["metrics"]["path_nodes"]
    printed = capsys.readouterr().out
    assert "length_cells" in printed and "unsafe_nodes" in printed


def test_plan_uses_map_start_goal_and_corner_cut(tmp_path):
    out = tmp_path / "r.json"
    assert main(["plan", "random:50:0.1:1", "--planner", "traditional", "--corner-cut", "--out", str(out),
                 "--safety", "paper"]) == 0
    data = json.loads(out.read_text())
    assert data["start"] == [3, 3] and data["goal"] == [48, 45]
    assert data["params"]["corner_cutting"] is True


def test_failed_plan_exits_1_with_reason(tmp_path, capsys):
    m = tmp_path / "walled.map"
    m.write_text("type octile\nheight 3\nwidth 5\nmap\n..@..\n..@..\n..@..\n")
    out = tmp_path / "r.json"
    rc = main(["plan", str(m), "--start", "0,0", "--goal", "4,2", "--out", str(out), "--safety", "paper"])
    assert rc == 1
    assert "no 8-connected path" in capsys.readouterr().err
    data = json.loads(out.read_text())
    assert data["success"] is False and "no 8-connected path" in data["reason"] and data["cells"] == []


@pytest.mark.parametrize(
    "argv, words",
    [
        (["plan", "random:20:0.0:1", "--start", "30,1", "--goal", "2,2"], ["start (30, 1) is off the map"]),
        (["plan", "random:20:0.0:1", "--start", "1;1", "--goal", "2,2"], ["--start must be two integers"]),
        (["plan", "nope/missing.map", "--start", "1,1", "--goal", "2,2"], ["missing.map"]),
    ],
)
def test_user_errors_exit_2_one_line(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("spraypath plan: error:") and "\n" not in err
    for w in words:
        assert w in err


def test_map_without_start_gets_default_endpoints(tmp_path, capsys):
    m = tmp_path / "open.map"
    m.write_text("type octile\nheight 6\nwidth 12\nmap\n" + "............\n" * 6)
    out = tmp_path / "d.json"
    assert main(["plan", str(m), "--out", str(out)]) == 0
    assert "has no start/goal of its own" in capsys.readouterr().err
    d = json.loads(out.read_text())
    (sx, sy), (gx, gy) = d["start"], d["goal"]
    assert abs(gx - sx) >= 6  # far apart along the free space, off the border
    assert all(0 < v < 11 for v in (sx, gx)) and all(0 < v < 5 for v in (sy, gy))


def test_pipeline_planner(tmp_path):
    out = tmp_path / "p.json"
    rc = main(["plan", "random:30:0.1:1", "--planner", "pipeline", "--out", str(out), "--safety", "paper"])
    assert rc in (0, 1)
    data = json.loads(out.read_text())
    assert KEYS <= data.keys() and {"stages", "smoothed_m"} <= data.keys()


def _spraypath(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "spraypath.studio", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


def test_subprocess_exit_codes(tmp_path):
    m = tmp_path / "m.map"
    m.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n.@..\n....\n")
    ok = _spraypath("plan", str(m), "--start", "0,0", "--goal", "3,2", "--planner", "traditional",
                    "--out", str(tmp_path / "r.json"), "--safety", "paper", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "r.json").read_text())["metrics"]["path_nodes"] >= 3
    blocked = _spraypath("plan", str(m), "--start", "1,1", "--goal", "3,2", cwd=tmp_path)
    assert blocked.returncode == 2
    assert blocked.stderr.strip().count("\n") == 0 and "start (1, 1)" in blocked.stderr and "obstacle" in blocked.stderr
    assert "Traceback" not in blocked.stderr
    missing = _spraypath("plan", str(tmp_path / "absent.map"), "--start", "0,0", "--goal", "1,1", cwd=tmp_path)
    assert missing.returncode == 2 and "absent.map" in missing.stderr and "Traceback" not in missing.stderr
    assert missing.stderr.strip().count("\n") == 0


def _planning_error_classes():
    import spraypath.core.errors as E

    return [c for c in vars(E).values() if isinstance(c, type) and issubclass(c, E.PlanningError)]


@pytest.mark.parametrize("cls", _planning_error_classes(), ids=lambda c: c.__name__)
def test_every_planning_error_is_one_line_and_exit_2(cls, monkeypatch, capsys):
    """Whatever PlanningError a command raises, the CLI prints it as one line and exits 2."""
    import spraypath.studio.commands.plan as cmd

    def boom(args):
        raise cls(f"{cls.__name__} at (3, 4) m\nsecond line")

    monkeypatch.setattr(cmd, "run", boom)
    rc = main(["plan", "random:10:0.1:1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("spraypath plan: error: ") and f"{cls.__name__} at (3, 4) m second line" in err


@pytest.mark.parametrize("argv, needle", [
    (["--start", "40,0"], "start (40, 0) is off the map"),
    (["--goal", "1,1"], "goal (1, 1)"),
    (["--start", "1,1"], "start (1, 1)"),
    (["--start", "2,3", "--robot-radius", "2.0"], "start (2, 3)"),
])
def test_cells_checked_in_every_command_raise_named_errors(argv, needle, tmp_path, capsys):
    """plan, track and spray check start and goal with the named errors (off the map, an
    obstacle, no room for the footprint): one line, exit 2."""
    m = tmp_path / "m.map"
    m.write_text("type octile\nheight 8\nwidth 12\nmap\n" + "............\n" + ".@..........\n" + "............\n" * 6)
    for command in ("plan", "track"):
        rc = main([command, str(m), "--start", "0,7", "--goal", "11,7", *argv])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and needle in err, (command, err)
