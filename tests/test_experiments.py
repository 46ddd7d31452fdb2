"""core.experiments: the paper's tables as data, the sweep engine (serial = pool = Dask), the report, the CLI."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from spraypath.core.experiments import (
    TABLE4,
    TABLE5,
    RunInfo,
    SweepError,
    Task,
    build_tasks,
    comparable,
    draw_map,
    evaluate_claims,
    paper_consistency,
    ratios,
    read_csv,
    run_sweep,
    run_task,
    summarise,
    write_report,
)
from spraypath.core.experiments.analysis import CLAIMS, Claim
from spraypath.core.experiments.runners import ABLATIONS, ASTAR_VARIANTS, REDRAW_STRIDE, apply_overrides
from spraypath.core.experiments.paper_tables import PAPER_START_GOAL, table4_row, table5_row

PAPER_DIR = Path(__file__).resolve().parent.parent.parent / "shared" / "paper"


# ------------------------------------------------------------------------------ paper tables
def _paper_text() -> str:
    files = sorted(PAPER_DIR.glob("*.txt"))
    if not files:
        pytest.skip(f"paper text not found in {PAPER_DIR}")
    return "\n".join(f.read_text() for f in files)


def _stats(cells: list[str]) -> list[tuple[float, float] | None]:
    out = []
    for c in cells:
        c = c.strip()
        if not c:
            out.append(None)
        elif "±" in c:
            m, s = c.split("±")
            out.append((float(m), float(s)))
        else:
            out.append((float(c), 0.0))
    return out


def test_table4_matches_the_paper_text_cell_by_cell():
    text = _paper_text()
    block = text[text.index("Table 4. Experimental data") :]
    rows = []
    size = None
    for line in block.splitlines()[2:]:
        if "±" not in line:
            if rows:
                break
            continue
        cells = line.split("\t")
        if cells[0].strip():
            size = int(cells[0].split("×")[0])
        planner = "traditional" if cells[1].startswith("Traditional") else "adaptive"
        rows.append((size, planner, _stats(cells[2:6])))
    assert len(rows) == len(TABLE4) == 8
    for (size, planner, stats), row in zip(rows, TABLE4):
        assert (row.size, row.planner) == (size, planner)
        mine = [row.time_s, row.length_cells, row.path_nodes, row.unsafe_nodes]
        assert [(s.mean, s.std) for s in mine] == stats


def test_table5_matches_the_paper_text_cell_by_cell():
    text = _paper_text()
    block = text[text.index("Table 5. Comparison of result parameters") :]
    rows = []
    density = None
    for line in block.splitlines()[2:]:
        if "algorithm" not in line:
            if rows:
                break
            continue
        cells = line.split("\t")
        if cells[0].strip():
            density = float(cells[0].strip().rstrip("%")) / 100.0
        planner = "traditional" if cells[1].startswith("Traditional") else "adaptive"
        rows.append((density, planner, _stats(cells[2:7])))
    assert len(rows) == len(TABLE5) == 10
    for (density, planner, (length, lratio, nodes, nratio, unsafe)), row in zip(rows, TABLE5):
        assert (row.density, row.planner) == (pytest.approx(density), planner)
        assert (row.length_cells.mean, row.length_cells.std) == length
        assert (row.path_nodes.mean, row.path_nodes.std) == nodes
        assert (row.unsafe_nodes.mean, row.unsafe_nodes.std) == unsafe
        got_l = None if row.length_ratio is None else (row.length_ratio.mean, row.length_ratio.std)
        got_n = None if row.node_ratio is None else (row.node_ratio.mean, row.node_ratio.std)
        assert (got_l, got_n) == (lratio, nratio)


def test_start_goal_pairs_match_sec_321():
    text = _paper_text()
    for size, (s, g) in PAPER_START_GOAL.items():
        assert f"{size}×{size} map: start point = ({s[0]}, {s[1]}); goal point = ({g[0]}, {g[1]})" in text


def test_table5_printed_ratios_are_traditional_over_adaptive():
    """The paper calls them 'improved vs traditional' (Sec 3.1); they are the inverse: flagged."""
    for d in (0.0, 0.05, 0.10, 0.15, 0.20):
        t, a = table5_row(d, "traditional"), table5_row(d, "adaptive")
        assert t.length_ratio.mean == pytest.approx(t.length_cells.mean / a.length_cells.mean, abs=0.01)
        assert t.node_ratio.mean == pytest.approx(t.path_nodes.mean / a.path_nodes.mean, abs=0.01)
        if d > 0:  # at 0% the two lengths are 3% apart, so both directions cannot be told apart by 0.01 at 5%+
            assert abs(t.length_ratio.mean - a.length_cells.mean / t.length_cells.mean) > 0.01
    flagged = {c.name for c in paper_consistency() if not c.consistent}
    assert {f"table5_length_ratio_{p}pct" for p in (0, 5, 10, 15, 20)} <= flagged
    assert {f"table5_node_ratio_{p}pct" for p in (0, 5, 10, 15, 20)} <= flagged


def test_paper_consistency_recomputes_from_the_tables():
    checks = {c.name: c for c in paper_consistency()}
    # Its node claim does follow from Table 4 (26.7% - 33% fewer) ...
    assert checks["table4_nodes_about_30pct_fewer"].consistent
    # ... its 35-50% unsafe claim does not (30x30 has 73% fewer), nor the 10% +- 1 length growth (30x30: 17%).
    assert not checks["table4_unsafe_35_50pct_fewer"].consistent
    assert not checks["table4_length_growth_10pct_pm1"].consistent
    # An 8-connected path from (3,3) to (48,45) is at least 3 + 42 sqrt 2 = 62.40 long; the paper prints 61.98.
    assert not checks["lower_bound_table4_50x50_traditional"].consistent
    assert checks["lower_bound_table4_200_traditional"].consistent
    # Table 4's 50x50 row and Table 5's 10% row share their means.
    t4, t5 = table4_row(50, "adaptive"), table5_row(0.10, "adaptive")
    assert t4.length_cells.mean == pytest.approx(t5.length_cells.mean, abs=0.01)


# ------------------------------------------------------------------------------ sweep engine
SMALL = dict(sizes=(30,), seeds=(1, 2, 3))


def _small_tasks() -> list[Task]:
    return build_tasks("table4", **SMALL) + build_tasks("table5", densities=(0.0, 0.2), seeds=(4, 5))


@pytest.fixture(scope="module")
def serial_records():
    return run_sweep(_small_tasks())


def test_sweep_record_shape(serial_records):
    tasks = _small_tasks()
    assert len(serial_records) == sum(len(t.variants) for t in tasks)
    nv = len(ASTAR_VARIANTS)
    for r in serial_records:
        assert r["variant"] in ASTAR_VARIANTS
        # the complete adaptive search (and every ablation of it) finds a path on every connected map
        assert r["success"], r["reason"]
        assert r["path_nodes"] >= 2 and 0 <= r["unsafe_le1"] <= r["unsafe_le_sqrt2"] <= r["path_nodes"]
        assert r["unsafe_nodes"] == r["unsafe_le1"]  # the paper profile's count
        assert 0 <= r["turns_over_45"] <= r["path_nodes"] - 2 and 0 <= r["mean_turn_deg"] <= r["max_turn_deg"] <= 180
        assert 0 <= r["knight_steps"] <= r["path_nodes"] - 1
        if r["variant"] in ("traditional", "adaptive:fixed8"):
            assert r["knight_steps"] == 0
        if r["variant"] == "traditional":
            assert r["turns_over_45"] == 0 or r["max_turn_deg"] > 45
        assert r["eq7_relaxed"] == (r["released_safety"] > 0)
        assert all(v is None or isinstance(v, (int, float, str, bool)) for v in r.values())
    # Order follows the tasks.
    assert [(r["experiment"], r["size"], r["density"], r["seed"]) for r in serial_records[::nv]] == [
        (t.experiment, t.size, t.density, t.seed) for t in tasks
    ]


def test_ablation_variants_change_only_their_term(serial_records):
    """Each ablation row is adaptive A* with one switch flipped: on the same map, the planner with the
    same params reproduces the recorded path length, and the Eq 7 variants match adaptive in its mode."""
    from spraypath.core.experiments.runners import _planner_params

    t = _small_tasks()[0]
    recs = {r["variant"]: r for r in serial_records[: len(ASTAR_VARIANTS)]}
    base = _planner_params(t, "adaptive")
    for v, fields in ABLATIONS.items():
        params = _planner_params(t, v)
        assert params == dataclasses.replace(base, **fields)
    same = "adaptive:" + base.eq7
    for k in ("length_cells", "path_nodes", "unsafe_le1", "expanded"):
        assert recs[same][k] == recs["adaptive"][k]
    assert recs["adaptive:fixed16"]["knight_steps"] >= 0


def test_run_task_is_pure(serial_records):
    t = _small_tasks()[1]
    nv = len(ASTAR_VARIANTS)
    again = comparable(run_task(t))
    assert again == comparable(serial_records[nv : 2 * nv])
    other = comparable(run_task(dataclasses.replace(t, seed=t.seed + 50)))
    assert other != again


def test_pool_equals_serial(serial_records):
    pooled = run_sweep(_small_tasks(), workers=2, chunk_size=2)
    assert comparable(pooled) == comparable(serial_records)


def test_dask_local_cluster_equals_serial(serial_records):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            got = run_sweep(_small_tasks(), scheduler=client, chunk_size=3)
    assert comparable(got) == comparable(serial_records)


def test_unreachable_scheduler_is_a_clear_error():
    pytest.importorskip("distributed")
    with pytest.raises(SweepError, match="cannot reach the Dask scheduler"):
        run_sweep(_small_tasks()[:1], scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)


def test_missing_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(SweepError, match="needs dask.distributed"):
        run_sweep(_small_tasks()[:1], scheduler="tcp://127.0.0.1:8786")


def test_unknown_experiment_and_bad_workers():
    with pytest.raises(SweepError, match="unknown experiment"):
        run_sweep([Task("nope", 30, 0.1, 1, ("adaptive",))])
    with pytest.raises(SweepError, match="workers"):
        run_sweep(_small_tasks()[:1], workers=0)
    with pytest.raises(ValueError, match="density"):
        Task("table4", 30, 1.5, 1, ("adaptive",))


def test_comparable_drops_only_wall_clock_fields():
    rec = {"time_s": 0.1, "stage_time_s": 2.0, "track_duration_s": 3.0, "x": math.nan, "n": 1}
    assert comparable([rec]) == [{"track_duration_s": 3.0, "x": None, "n": 1}]


# ------------------------------------------------------------------------------ maps and redraws
def test_redraws_give_connected_maps_with_derived_seeds():
    from spraypath.core.generators import random_map
    from spraypath.core.planners import AStarParams, plan

    start, goal = (1, 1), (10, 10)
    redrawn = 0
    for seed in range(12):
        grid, map_seed, k = draw_map(12, 0.42, seed, start, goal)
        assert map_seed == seed + REDRAW_STRIDE * k
        if grid is None:
            continue
        redrawn += k > 0
        # Oracle: traditional A* without corner cutting (4-connectivity's equivalent) finds a path.
        res = plan(grid, start, goal, planner="traditional", params=AStarParams(corner_cutting=False))
        assert res.success
        # And the draw before the accepted one was disconnected.
        if k > 0:
            prev = random_map(12, 0.42, seed=seed + REDRAW_STRIDE * (k - 1), keep_free=(start, goal))
            assert not plan(prev, start, goal, planner="traditional", params=AStarParams(corner_cutting=False)).success
    assert redrawn > 0  # 42% obstacles on 12x12 disconnects some maps


def test_apply_overrides_nested_and_unknown():
    @dataclasses.dataclass(frozen=True)
    class Inner:
        alpha: float = 0.1

    @dataclasses.dataclass(frozen=True)
    class Outer:
        q: Inner = Inner()
        flag: bool = True

    o = apply_overrides(Outer(), {"q.alpha": 1, "flag": False})
    assert o == Outer(q=Inner(alpha=1.0), flag=False) and isinstance(o.q.alpha, float)
    with pytest.raises(ValueError, match="no field 'beta'"):
        apply_overrides(Outer(), {"q.beta": 1})
    with pytest.raises(ValueError, match="true or false"):
        apply_overrides(Outer(), {"flag": 3})


# ------------------------------------------------------------------------------ analysis
def _fake(seed, variant, ok=True, **m):
    base = dict(experiment="table4", params="", size=30, density=0.1, seed=seed, variant=variant, success=ok, redraws=0)
    return base | m


def test_summarise_pairs_maps_and_matches_numpy():
    recs = []
    rng = np.random.default_rng(0)
    vals = {}
    for s in range(1, 7):
        for v in ("traditional", "adaptive"):
            x = float(rng.uniform(10, 20))
            ok = not (s == 3 and v == "adaptive")
            recs.append(_fake(s, v, ok, length_cells=x if ok else None))
            vals[(s, v)] = x
    rows = {r["variant"]: r for r in summarise(recs, metrics=("length_cells",))}
    assert rows["adaptive"]["n_failed"] == 1 and rows["traditional"]["n_failed"] == 0
    paired = [s for s in range(1, 7) if s != 3]
    for v in ("traditional", "adaptive"):
        x = np.array([vals[(s, v)] for s in paired])
        assert rows[v]["n_paired"] == 5
        assert rows[v]["length_cells_mean"] == pytest.approx(x.mean())
        assert rows[v]["length_cells_std"] == pytest.approx(x.std(ddof=1))


def test_claim_verdicts_follow_the_numbers():
    c = Claim("k", "table4", "about 30% fewer", "x", "path_nodes", -40.0, -20.0)
    rows = [dict(size=s, density=0.1, path_nodes=r, paper_path_nodes=0.7) for s, r in ((30, 0.7), (50, 0.95))]
    (res,) = evaluate_claims(rows, "table4", claims=(c,))
    assert res.verdict == "partly" and res.paper_verdict == "agrees" and res.same_direction
    rows[0]["path_nodes"] = 1.1
    (res,) = evaluate_claims(rows, "table4", claims=(c,))
    assert res.verdict == "disagrees" and not res.same_direction


def test_paper_own_ratios_pass_its_node_claim():
    """Feeding the paper's own Table 4 means through ratios() reproduces its 'about 30% fewer nodes'."""
    recs = []
    for row in TABLE4:
        recs.append(
            _fake(1, row.planner, size=row.size, path_nodes=row.path_nodes.mean, length_cells=row.length_cells.mean,
                  unsafe_le1=row.unsafe_nodes.mean, time_s=row.time_s.mean)
        )
    rr = ratios(summarise(recs, metrics=("path_nodes", "length_cells", "unsafe_le1", "time_s")),
                metrics=("path_nodes", "length_cells", "unsafe_le1", "time_s"))
    for r in rr:
        for m in ("path_nodes", "length_cells", "unsafe_le1", "time_s"):
            assert r[m] == pytest.approx(r[f"paper_{m}"])
    by = {c.claim.key: c for c in evaluate_claims(rr, "table4")}
    assert by["nodes_30pct_fewer"].verdict == "agrees"
    assert by["unsafe_35_50pct_fewer"].verdict == "partly"  # 30x30: 73% fewer
    assert {c.key for c in CLAIMS if c.experiment == "table4"} == set(by)


# ------------------------------------------------------------------------------ report files
def test_report_files_parse(tmp_path, serial_records):
    recs4 = [r for r in serial_records if r["experiment"] == "table4"]
    paths, console = write_report(tmp_path / "t4", recs4, RunInfo("table4", n_tasks=3, seeds=(1, 2, 3)), plots=False)
    back = read_csv(paths["records"])
    assert len(back) == len(recs4)
    assert list(back[0]) == list(recs4[0])
    assert comparable(back) == comparable(recs4)
    summary = read_csv(paths["summary"])
    assert {(r["size"], r["variant"]) for r in summary} == {(30, v) for v in ASTAR_VARIANTS}
    assert {"unsafe_le1_mean", "unsafe_le_sqrt2_mean", "turns_over_45_mean", "knight_share_mean"} <= set(summary[0])
    assert {"unsafe_le1", "unsafe_le_sqrt2", "turns_over_45", "mean_turn_deg", "max_turn_deg"} <= set(back[0])
    assert {"length_cells_mean", "length_cells_std", "n_failed", "n_paired"} <= set(summary[0])
    md = paths["report"].read_text()
    assert "## Table 4: ours beside the paper's" in md and "## Verdicts on the paper's claims" in md
    assert "36.284 ± 1.2" in md and "42.614 ± 1.5" in md  # the paper's 30x30 cells
    ours = next(r for r in summary if r["variant"] == "adaptive")["length_cells_mean"]
    assert f"{ours:.2f}" in md  # our mean, beside it
    assert "table5_length_ratio_10pct" in md  # the paper's own inconsistency, flagged
    assert "Table 4" in console and "Verdicts on the paper's claims" in console
    for section in ("## Ablations", "## Eq 7 sensitivity", "## Smoothness"):
        assert section in md
    # the explanations quote this run's numbers: the pooled ablation ratio of the length appears
    from spraypath.core.experiments.report import _pooled

    rows = [r for r in summary]
    for v in ("adaptive", "adaptive:no-stage", "adaptive:no-heading"):
        assert f"{_pooled(rows, v, 'length_cells'):.3f}" in md
    # ... and no template causal text remains
    for stale in ("rarely takes knight moves", "gives adaptive A* fewer", "so it detours", "outweighs the fewer"):
        assert stale not in md

    recs5 = [r for r in serial_records if r["experiment"] == "table5"]
    paths5, _ = write_report(tmp_path / "t5", recs5, RunInfo("table5"), plots=False)
    md5 = paths5["report"].read_text()
    assert "## Table 5: ours beside the paper's" in md5 and "61.55 ± 1.5" in md5 and "1.033 ± 0.05" in md5
    assert len(read_csv(paths5["ratios"])) == 2


def test_plots_written_or_skipped(tmp_path, serial_records, monkeypatch):
    recs4 = [r for r in serial_records if r["experiment"] == "table4"]
    pytest.importorskip("matplotlib")
    paths, _ = write_report(tmp_path / "a", recs4, RunInfo("table4"))
    assert paths["ratios.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    paths, _ = write_report(tmp_path / "b", recs4, RunInfo("table4"))
    assert "matplotlib is not installed" in paths["report"].read_text()
    assert not list((tmp_path / "b").glob("*.png"))


# ------------------------------------------------------------------------------ CLI
def test_cli_tiny_run(tmp_path, capsys):
    from spraypath.studio.cli import main

    out = tmp_path / "o"
    rc = main(["experiment", "table5", "--seeds", "2", "--densities", "0%,10%", "--out", str(out),
               "--no-plots", "--no-progress"])
    assert rc == 0
    assert len(read_csv(out / "records.csv")) == 2 * 2 * len(ASTAR_VARIANTS)
    assert "Table 5" in capsys.readouterr().out


def test_cli_eq7_option(tmp_path, capsys):
    from spraypath.studio.cli import main

    out = tmp_path / "e"
    rc = main(["experiment", "table4", "--sizes", "30", "--seeds", "2", "--eq7", "inclusive", "--out", str(out),
               "--no-plots", "--no-progress"])
    assert rc == 0
    recs = read_csv(out / "records.csv")
    by = {(r["seed"], r["variant"]): r for r in recs}
    for seed in (1, 2):  # --eq7 sets adaptive's mode: it equals the inclusive row, not (necessarily) the strict one
        for k in ("length_cells", "path_nodes", "unsafe_le1"):
            assert by[(seed, "adaptive")][k] == by[(seed, "adaptive:inclusive")][k]
    assert "Eq 7 **inclusive**" in (out / "report.md").read_text()
    assert main(["experiment", "table4", "--eq7", "loose"]) == 2
    assert "--eq7" in capsys.readouterr().err


def test_cli_param_grid(tmp_path):
    from spraypath.studio.cli import main

    out = tmp_path / "g"
    rc = main(["experiment", "table4", "--sizes", "30", "--seeds", "1", "--out", str(out), "--no-plots",
               "--no-progress", "--param", "adaptive.safety_threshold_cells=1.0,1.5"])
    assert rc == 0
    recs = read_csv(out / "records.csv")
    assert sorted({r["params"] for r in recs}) == [
        "adaptive.safety_threshold_cells=1.0",
        "adaptive.safety_threshold_cells=1.5",
    ]
    assert (out / "report.md").read_text().count("# Parameters:") == 2


@pytest.mark.parametrize(
    "argv",
    [
        ["experiment", "table9"],
        ["experiment", "table4", "--seeds", "x"],
        ["experiment", "table4", "--seeds", "0"],
        ["experiment", "table4", "--sizes", "3"],
        ["experiment", "table4", "--densities", "10"],
        ["experiment", "table4", "--densities", "150%"],
        ["experiment", "table4", "--workers", "0"],
        ["experiment", "table4", "--param", "adaptive.nope=1", "--sizes", "30", "--seeds", "1"],
        ["experiment", "table4", "--param", "foo=1"],
        ["experiment", "pipeline", "--param", "tracking.dwa.nope=1", "--sizes", "30", "--seeds", "1"],
        ["experiment", "pipeline", "--param", "pipeline.qlearning.alpha=x", "--sizes", "30", "--seeds", "1"],
    ],
)
def test_cli_bad_options_exit_2_with_one_line(argv, capsys):
    from spraypath.studio.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spraypath experiment: error:"), err


# ------------------------------------------------------------------------------ pipeline ablations
@pytest.fixture(scope="module")
def pipeline_records():
    from spraypath.core.experiments.runners import PIPELINE_VARIANTS

    return run_sweep(build_tasks("pipeline", sizes=(30,), seeds=(1,), variants=PIPELINE_VARIANTS))


def test_pipeline_records_before_after(pipeline_records):
    by = {r["variant"]: r for r in pipeline_records}
    assert set(by) == {"traditional", "traditional+bspline", "adaptive", "adaptive+q", "full", "adaptive+q:paper",
                       "full:paper", "adaptive+dwa", "full+dwa"}
    for v in ("traditional", "traditional+bspline", "adaptive", "adaptive+q", "full", "adaptive+q:paper", "full:paper"):
        r = by[v]
        assert r["success"] and r["path_nodes"] >= 2
        assert r["astar_time_s"] is not None and r["time_s"] >= r["astar_time_s"]
        if "+q" not in v and not v.startswith("full"):  # no repair: the final path is the A* path
            assert (r["unsafe_after"], r["seg_unsafe_after"]) == (r["unsafe_before"], r["seg_unsafe_before"])
            assert r["length_cells"] == pytest.approx(r["length_before_cells"])
    # The same A* path enters adaptive, adaptive+q and full; full = adaptive+q then smoothed.
    assert by["adaptive"]["unsafe_before"] == by["adaptive+q"]["unsafe_before"] == by["full"]["unsafe_before"]
    assert by["full"]["unsafe_after"] == by["adaptive+q"]["unsafe_after"]
    assert by["full"]["curve_length_m"] is not None and by["adaptive+q"].get("curve_length_m") is None
    # the paper's Q-learning repairs the same A* path, with its own (single-round) result
    assert by["adaptive+q:paper"]["unsafe_before"] == by["adaptive+q"]["unsafe_before"]
    assert by["full:paper"]["unsafe_after"] == by["adaptive+q:paper"]["unsafe_after"]
    for r in pipeline_records:
        if r["success"] and r.get("unsafe_le_sqrt2_after") is not None:
            assert r["unsafe_after"] <= r["unsafe_le_sqrt2_after"]
    for v in ("adaptive+dwa", "full+dwa"):
        r = by[v]
        assert isinstance(r["track_success"], bool) and r["track_collisions"] in (0, 1)
        assert r["track_success"] == (r["track_reason"] == "goal")
        assert r["plan_source"].startswith("pipeline" if v == "full+dwa" else "adaptive")


def test_pipeline_tracking_is_deterministic(pipeline_records):
    t = build_tasks("pipeline", sizes=(30,), seeds=(1,), variants=("full+dwa",))[0]
    again = comparable(run_task(t))
    assert again == comparable([r for r in pipeline_records if r["variant"] == "full+dwa"])
    assert "track_dwa_step_time_s" not in again[0]  # wall clock, dropped


def test_pipeline_pool_equals_serial():
    tasks = build_tasks("pipeline", sizes=(30,), seeds=(2, 3), variants=("adaptive", "adaptive+q", "full"))
    assert comparable(run_sweep(tasks, workers=2, chunk_size=1)) == comparable(run_sweep(tasks))


def test_pipeline_report(tmp_path, pipeline_records):
    paths, console = write_report(tmp_path, pipeline_records, RunInfo("pipeline"), plots=False)
    md = paths["report"].read_text()
    assert "## Pipeline ablations: planning stages" in md and "## Pipeline ablations: DWA tracking" in md
    assert "## Verdicts on the paper's pipeline claims" in md and "## Our Q-learning against the paper's own" in md
    summary = read_csv(paths["summary"])
    assert {r["variant"] for r in summary} == {r["variant"] for r in pipeline_records}
    assert len(read_csv(paths["records"])) == len(pipeline_records)


def test_paper_q_params():
    from spraypath.core.experiments.runners import PAPER_Q, _pipeline_params

    t = build_tasks("pipeline", sizes=(30,), seeds=(4,), variants=("full:paper",),
                    options={"pipeline.qlearning.clearance_weight": 5.0})[0]
    pp = _pipeline_params(t, "full:paper")
    assert pp.mode == "full" and pp.qlearning.seed == 4
    assert {k: getattr(pp.qlearning, k) for k in PAPER_Q} == PAPER_Q  # wins over --param
    assert _pipeline_params(t, "full").qlearning.clearance_weight == 5.0
    with pytest.raises(ValueError, match="suffix"):
        _pipeline_params(t, "full:mine")


def test_pipeline_claims_follow_the_numbers():
    from spraypath.core.experiments.analysis import PipelineClaim, evaluate_pipeline_claims

    c = PipelineClaim("k", "t", "s", ("adaptive+q", "unsafe_after"), "<", ("adaptive", "unsafe_after"))
    rows = [dict(size=s, density=0.1, variant=v, unsafe_after_mean=u)
            for s, v, u in ((30, "adaptive", 10.0), (30, "adaptive+q", 6.0), (50, "adaptive", 10.0), (50, "adaptive+q", 12.0))]
    (res,) = evaluate_pipeline_claims(rows, claims=(c,))
    assert res.holds == (True, False) and res.verdict == "partly"


# ------------------------------------------------------------------ structure: no cycle, no side effects
def _relative_imports(path):
    """Modules of core.experiments that ``path`` imports (relative imports, local ones included)."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(a.name for a in node.names)
    return out


def test_experiments_package_has_no_import_cycle_and_the_engine_knows_no_experiment():
    from pathlib import Path

    pkg = Path(__file__).resolve().parent.parent / "core" / "experiments"
    mods = {p.stem: p for p in pkg.glob("*.py") if p.stem != "__init__"}
    graph = {m: _relative_imports(p) & set(mods) for m, p in mods.items()}
    assert graph["sweep"] == set(), graph["sweep"]
    src = (pkg / "sweep.py").read_text(encoding="utf-8")
    assert "import_module(\"core." not in src and "register" not in src
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for n in graph[m]:
            assert state.get(n) != 1, f"import cycle: {' -> '.join([*stack, m, n])}"
            if n not in state:
                visit(n, [*stack, m])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [])


def test_every_task_names_its_runner_and_warm_up():
    from spraypath.core.experiments.robustness import RobustTask, run_robust_task
    from spraypath.core.experiments.runners import run_astar_map, run_pipeline_map

    t4 = build_tasks("table4", sizes=[30], seeds=[1])[0]
    assert t4.runner is run_astar_map and t4.warm == ("planners",)
    tp = build_tasks("pipeline", sizes=[30], seeds=[1])[0]
    assert tp.runner is run_pipeline_map and "pipeline" in tp.warm
    rt = RobustTask("tunnel", 1, "nominal")
    assert rt.runner is run_robust_task and rt.warm == ("tracking",)
    import pickle

    assert pickle.loads(pickle.dumps(t4)) == t4  # the runner travels by reference to pool and dask workers


def test_pool_jobs_repair_on_one_thread(monkeypatch):
    """A process-pool or Dask job (run_chunk) runs its repairs on one thread: N worker processes on
    N cores must not each start N repair threads."""
    from spraypath.core.experiments import sweep
    from spraypath.core.safety import qlearning

    seen = []
    monkeypatch.setattr(sweep, "run_task", lambda t: seen.append(qlearning.resolve_workers(None)) or [])
    sweep.run_chunk([object(), object()])
    assert seen == [1, 1]
    assert qlearning.resolve_workers(None) >= 1 and qlearning.resolve_workers(None) == qlearning._threads.cores()
