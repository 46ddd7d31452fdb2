"""The robustness sweep: records, nominal safety, serial = pool = Dask, report, CLI."""

from __future__ import annotations

import csv

import pytest

from spraypath.core.experiments.robustness import (CONDITIONS, RobustTask, available_maps, build_robust_tasks, nav2_start_goal,
                                         resolve_map, run_robust_task)
from spraypath.core.experiments.robustness_report import RobustRunInfo, summarise_robustness, write_robustness_report
from spraypath.core.experiments.sweep import comparable, run_sweep
from spraypath.studio.cli import main


def _tasks():
    return build_robust_tasks(seeds=[1, 2], conditions=["nominal", "delay", "pedestrians"], maps=["tunnel"],
                              variants=("baseline", "latency"), use_pipeline=False)


@pytest.fixture(scope="module")
def serial_records():
    return run_sweep(_tasks())


def test_records_have_the_columns_and_one_row_per_variant(serial_records):
    assert len(serial_records) == 2 * 3 * 2
    for col in ("condition", "seed", "success", "collisions", "min_clearance_m", "oscillation", "time_to_goal_s",
                "path_error_mean_m", "replans", "stuck_events", "recovered_events", "variant", "at_fault",
                "contacts_static", "contacts_mover", "struck_while_stopped", "oscillating_0.5", "oscillating_0.7"):
        assert all(col in r for r in serial_records), col
    peds = [r for r in serial_records if r["condition"] == "pedestrians"]
    assert all(r["pedestrians"] >= 1 for r in peds)


def test_nominal_condition_never_collides():
    maps = ["tunnel"] + (["depot"] if "depot" in available_maps(["depot"])[0] else [])
    recs = []
    for m in maps:
        for s in (1, 2, 3):
            recs += run_robust_task(RobustTask(m, s, "nominal", ("baseline",)))
    planned = [r for r in recs if r["planned"]]
    assert len(planned) >= 6
    assert sum(r["collisions"] for r in planned) == 0
    assert sum(r["contacts_static"] + r["contacts_mover"] + r["struck_while_stopped"] for r in planned) == 0
    assert all(r["min_clearance_m"] >= 0.4 for r in planned)


def test_pool_and_dask_give_the_serial_records(serial_records):
    pooled = run_sweep(_tasks(), workers=2, chunk_size=2)
    assert comparable(pooled) == comparable(serial_records)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            got = run_sweep(_tasks(), scheduler=client, chunk_size=4)
    assert comparable(got) == comparable(serial_records)


def test_a_task_is_pure_and_seeds_matter():
    t = RobustTask("tunnel", 3, "combined", ("baseline",), use_pipeline=False)
    a, b = comparable(run_robust_task(t)), comparable(run_robust_task(t))
    assert a == b
    other = comparable(run_robust_task(RobustTask("tunnel", 4, "combined", ("baseline",), use_pipeline=False)))
    assert other != a


def test_variants_without_delay_are_the_same_dwa(serial_records):
    by = {}
    for r in serial_records:
        by.setdefault((r["condition"], r["seed"]), {})[r["variant"]] = r
    for (cond, _s), d in by.items():
        if cond != "delay":
            assert comparable([dict(d["baseline"], variant="")]) == comparable([dict(d["latency"], variant="")])


def test_nav2_start_goal_is_seeded_and_clear(ros_maps_dir):
    _, grid, *_ = resolve_map("depot", 1, use_pipeline=False)
    s1 = nav2_start_goal(grid, 1)
    assert s1 == nav2_start_goal(grid, 1) and s1 != nav2_start_goal(grid, 2)
    cc = grid.clearance_m
    for c in s1:
        assert cc[c[1], c[0]] >= 0.55
    d = grid.cell_to_world(s1[1]) - grid.cell_to_world(s1[0])
    assert 6.0 <= float((d ** 2).sum()) ** 0.5 <= 15.0


def test_bad_task_values_raise():
    with pytest.raises(ValueError, match="unknown condition"):
        RobustTask("tunnel", 1, "earthquake")
    with pytest.raises(ValueError, match="unknown map"):
        RobustTask("mars", 1, "nominal")
    with pytest.raises(ValueError, match="not a map file"):
        RobustTask("/nonexistent/dir/mars.yaml", 1, "nominal")
    with pytest.raises(ValueError, match="DWA variant"):
        RobustTask("tunnel", 1, "nominal", ("fancy",))


def test_report_files(serial_records, tmp_path):
    info = RobustRunInfo(command="test", wall_s=10.0, n_tasks=6, seeds=(1, 2), maps=("tunnel",))
    paths, console = write_robustness_report(tmp_path, serial_records, info)
    text = paths["report"].read_text()
    assert "Wilson" in text and "20%" in text and "against the baseline" in text and "runs/s" in text
    assert "turns too late at a corner" not in text  # no causal claim without its number
    rows = list(csv.DictReader(open(paths["records"])))
    assert len(rows) == len(serial_records)
    assert list(rows[0])[:12] == ["condition", "seed", "map", "map_spec", "variant", "success", "at_fault",
                                  "contacts_static", "contacts_mover", "struck_while_stopped", "min_clearance_m",
                                  "oscillation"]
    summ = summarise_robustness(serial_records)
    nom = [r for r in summ if r["condition"] == "nominal"]
    assert nom and all(r["at_fault_collisions"] == 0 and r["success_ci_low"] <= r["success_rate"] <= r["success_ci_high"]
                       for r in nom)
    # all successes: the upper bound is exactly 1 (clamped at the call site)
    assert all(r["success_ci_high"] == 1.0 for r in summ if r["successes"] == r["runs"])
    pytest.importorskip("matplotlib")
    assert (tmp_path / "success_rate.png").stat().st_size > 1000
    assert "nominal" in console


def test_cli_runs_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "rob"
    rc = main(["experiment", "robustness", "--seeds", "1", "--conditions", "nominal,slip", "--maps", "tunnel",
               "--no-pipeline", "--no-plots", "--no-progress", "--out", str(out)])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "records.csv")))
    assert {r["condition"] for r in rows} == {"nominal", "slip"} and len(rows) == 4
    capsys.readouterr()
    assert main(["experiment", "robustness", "--conditions", "nominal,earthquake", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "earthquake" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["experiment", "robustness", "--maps", "moon", "--out", str(out)]) == 2
    assert main(["experiment", "robustness", "--sizes", "30", "--out", str(out)]) == 2


def test_every_condition_is_described():
    assert {"nominal", "pose", "delay", "slip", "sensing", "turning", "pedestrians", "small", "combined"} <= set(CONDITIONS)
    assert not CONDITIONS["nominal"].disturbances.active
    assert all(c.disturbances.active for n, c in CONDITIONS.items() if n != "nominal")
