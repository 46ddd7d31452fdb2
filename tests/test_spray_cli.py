"""``spraypath spray``: JSON keys, CSV, --plan input, --pass standoff, exit codes and one-line errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from spraypath.studio.cli import main

KEYS = {"coverage", "area_coverage", "wall_length_m", "covered_length_m", "uncovered", "stations", "time_s", "params"}
STATION_KEYS = {"x_m", "y_m", "yaw_rad", "targets", "spray_s"}


@pytest.fixture(scope="module")
def tunnel_plan(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    out = d / "plan.json"
    assert main(["plan", "tunnel:7", "--planner", "pipeline", "--out", str(out)]) == 0
    return out


def test_spray_from_a_plan_file_writes_the_report_and_stations(tmp_path, tunnel_plan, capsys):
    out, stations = tmp_path / "spray.json", tmp_path / "stations.csv"
    rc = main(["spray", "tunnel:7", "--plan", str(tunnel_plan), "--out", str(out), "--csv", str(stations)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert KEYS <= d.keys()
    assert 0 < d["coverage"] <= 1 and 0 < d["area_coverage"] <= 1
    assert d["covered_length_m"] == pytest.approx(d["coverage"] * d["wall_length_m"])
    assert d["stations"] and all(STATION_KEYS <= s.keys() for s in d["stations"])
    assert d["time_s"] == pytest.approx(d["drive_s"] + d["setup_s"] + d["spray_s"])
    assert d["time_s"] == pytest.approx(d["drive_s"] + sum(s["spray_s"] for s in d["stations"]) + d["setup_s"])
    for poly in d["uncovered"]:
        a = np.asarray(poly)
        assert a.ndim == 2 and a.shape[1] == 2
        assert (a >= 0).all() and (a[:, 0] <= 40).all() and (a[:, 1] <= 20).all()  # metres on the 40 x 20 m map
    rows = list(csv.DictReader(stations.open()))
    assert len(rows) == len(d["stations"])
    assert float(rows[0]["x_m"]) == pytest.approx(d["stations"][0]["x_m"], abs=1e-4)
    assert d["params"]["reach_m"] == [0.5, 3.5]
    assert "coverage" in capsys.readouterr().out


def test_spray_plans_itself_and_reach_grows_coverage(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["spray", "tunnel:7", "--reach-m", "0.5,2", "--out", str(a)]) == 0
    assert main(["spray", "tunnel:7", "--reach-m", "0.5,4", "--standoff-m", "1,1.5", "--out", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert db["coverage"] >= da["coverage"] and db["params"]["reach_m"] == [0.5, 4.0]


def test_spray_standoff_pass_compares_with_transit(tmp_path):
    out = tmp_path / "pass.json"
    assert main(["spray", "tunnel:7", "--pass", "standoff", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["route"] == "standoff"
    c = d["compare"]
    assert c["standoff"]["coverage"] == pytest.approx(d["coverage"])
    assert c["standoff"]["length_m"] > c["transit"]["length_m"]
    assert c["standoff"]["good_area_fraction"] > c["transit"]["good_area_fraction"]


@pytest.mark.parametrize("argv, words", [
    (["--reach-m", "3"], "--reach-m"),
    (["--reach-m", "2,1"], "--reach-m"),
    (["--standoff-m", "a,b"], "--standoff-m"),
    (["--out", "x.txt"], "--out"),
    (["--csv", "nowhere/dir/x.csv"], "--csv"),
    (["--start", "0,0", "--goal", "5,5"], "start"),
    (["--wall-height-m", "-1"], "wall_height_m"),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, words):
    rc = main(["spray", "tunnel:7", *argv])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def test_bad_plan_files(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    for text, words in (("{", "not a readable JSON"), ('{"success": false, "reason": "blocked"}', "no path"),
                        ('{"points_m": [[1000, 1000]]}', "off the map"), ('{"cells": []}', "no 'smoothed_m'"),
                        ('{"points_m": [["a", 1]]}', "list")):
        bad.write_text(text)
        assert main(["spray", "tunnel:7", "--plan", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err
    assert main(["spray", "tunnel:7", "--plan", str(tmp_path / "missing.json")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_no_path_exits_1(tmp_path, capsys):
    m = tmp_path / "walled.map"
    m.write_text("type octile\nheight 3\nwidth 5\nmap\n..@..\n..@..\n..@..\n")
    assert main(["spray", str(m), "--start", "0,0", "--goal", "4,2"]) == 1
    assert "no path" in capsys.readouterr().err
