"""`spraypath studio`: user errors are one line and exit status 2, before any server starts."""

from __future__ import annotations

import pytest

from spraypath.studio.cli import main


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["studio", "no-such-map.map"], "not found"),
        (["studio", "random:abc"], "bad map spec"),
        (["studio", "--port", "70000"], "--port"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, needle, capsys, tmp_path):
    assert main(argv + ["--workspace", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("spraypath studio: error:") and needle in err
    assert "\n" not in err  # one line, no traceback


def test_unwritable_workspace_is_a_user_error(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["studio", "random:10:0.1:1", "--workspace", str(f / "sub")]) == 2
    assert "workspace" in capsys.readouterr().err


def test_defaults_bind_localhost_and_open_the_bundled_map():
    from spraypath.studio.cli import build_parser

    args = build_parser().parse_args(["studio"])
    assert args.host == "127.0.0.1" and args.port == 8080 and args.map is None
