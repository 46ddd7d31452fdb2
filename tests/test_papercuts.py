"""Papercuts a new user hits: advice worded for the entry point that gives it, options the advice
names that the command takes, messages that say what is wrong where it is wrong."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from core.io import MapLoadWarning, load_map
from studio.cli import main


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
