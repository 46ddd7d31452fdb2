"""``experiment robustness`` with the robot of the command line (issue 26): the footprint options
of plan/track, validated as they are, reach the plans, the simulator and every output."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from spraypath.core.experiments.robustness import RobustTask, build_robust_tasks, resolve_map, run_robust_task
from spraypath.core.robot import RobotParams
from spraypath.studio.cli import main

CARRIER = RobotParams(length_m=2.0, width_m=1.0)


def test_a_rectangle_runs_end_to_end_and_every_output_names_it(tmp_path, capsys):
    out = tmp_path / "rob"
    rc = main(["experiment", "robustness", "--seeds", "1", "--conditions", "nominal", "--maps", "tunnel",
               "--variants", "baseline", "--robot-length", "2.0", "--robot-width", "1.0", "--no-pipeline",
               "--no-plots", "--no-progress", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    rows = list(csv.DictReader(open(out / "records.csv")))
    assert len(rows) == 1 and rows[0]["footprint"] == CARRIER.describe_footprint()
    assert rows[0]["planned"] == "True"
    summ = list(csv.DictReader(open(out / "summary.csv")))
    assert summ and all(r["footprint"] == CARRIER.describe_footprint() for r in summ)
    report = (out / "report.md").read_text()
    assert f"- robot: {CARRIER.describe_footprint()}, margin 0.1 m" in report


def test_the_rectangle_is_what_is_planned_and_tracked():
    """The task's rectangle is planned with its heading (the lattice, every motion proved clear for
    the polygon) for another path than the disc's, and the records name it."""
    spec, grid, start, goal, pp = resolve_map("tunnel", 1, use_pipeline=False, robot=CARRIER)
    assert pp.success and pp.source == "lattice"
    assert pp.details["footprint"] == CARRIER.describe_footprint() and pp.details["footprint_clear"]
    assert pp.details["min_clearance_m"] > 0.0
    path = np.asarray(pp.path_m)
    disc = resolve_map("tunnel", 1, use_pipeline=False)
    assert not np.array_equal(np.asarray(disc[4].path_m), path)  # planned for another footprint
    rec, = run_robust_task(RobustTask("tunnel", 1, "nominal", ("baseline",), use_pipeline=False, robot=CARRIER))
    assert rec["footprint"] == CARRIER.describe_footprint() and rec["robot_margin_m"] == 0.1
    assert rec["planned"] and rec["min_clearance_m"] is not None and math.isfinite(rec["min_clearance_m"])
    drec, = run_robust_task(RobustTask("tunnel", 1, "nominal", ("baseline",), use_pipeline=False))
    assert drec["footprint"] == RobotParams().describe_footprint()


def test_tasks_carry_the_robot_and_reject_a_non_robot():
    ts = build_robust_tasks(seeds=[1, 2], conditions=["nominal"], maps=["tunnel"], robot=CARRIER)
    assert len(ts) == 2 and all(t.robot == CARRIER for t in ts)
    with pytest.raises(ValueError, match="robot must be a RobotParams"):
        RobustTask("tunnel", 1, "nominal", robot="1x2")


@pytest.mark.parametrize("argv,needle", [
    (["--robot-length", "0", "--robot-width", "1.0"], "length_m must be in (0, 100]"),
    (["--robot-length", "2.0"], "needs RobotParams.width_m"),
    (["--robot-length", "2.0", "--robot-width", "nan"], "width_m must be finite"),
    (["--robot-length", "2.0", "--robot-width", "1.0", "--robot-offset", "1.5"], "outside the body"),
    (["--robot-offset", "0.2"], "needs a rectangular footprint"),
    (["--set", "robot.radius_m=-1"], "radius_m must be in (0, 50]"),
    (["--set", "safety.profile=paper"], "unknown parameter section 'safety'"),
    (["--set", "robot.colour=red"], "unknown parameter robot.colour"),
])
def test_a_bad_footprint_is_one_line_and_exit_2(tmp_path, capsys, argv, needle):
    rc = main(["experiment", "robustness", "--seeds", "1", "--conditions", "nominal", "--maps", "tunnel", *argv,
               "--no-progress", "--out", str(tmp_path / "rob")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "rob" / "records.csv").exists()
