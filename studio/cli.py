"""The ``spraypath`` console script: one parser, one module per subcommand.

Each module in :mod:`studio.commands` exposes ``register(subparsers)``, which adds its parser and
sets ``func``. Modules import ``core`` (and viser, for ``studio``) lazily inside ``func`` so that
``spraypath --help`` stays fast. Errors a user can cause (a bad map file, a blocked start, a bad
parameter) become one line on stderr and exit status 2, never a traceback; anything unexpected is
one line and exit status 1, with ``--debug`` printing the traceback.

Every subcommand also takes (added here, so command modules need not):

* ``--max-cells N``: the cap on a map's cells (default :data:`core.io.limits.DEFAULT_MAX_CELLS`),
  for users who mean to load or generate a bigger map;
* ``--debug``: print the traceback of any error.

Values that look like negative numbers (``--start -1,3``, ``--seed -5``, ``--margin -1e-3``) are
taken as option values, not as options, so the command's own check names what is wrong.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

COMMANDS = ("plan", "track", "spray", "convert", "generate", "experiment", "studio")

_NEGATIVE_VALUE = re.compile(r"^-\.?\d")
"""An argument starting like a negative number (``-1,3``, ``-5``, ``-.5``, ``-1e-3``) is a value:
no spraypath option starts with a digit (the rule Python 3.13's argparse adopted)."""


class SpraypathParser(argparse.ArgumentParser):
    """ArgumentParser that reads ``-1,3`` as a value (see :data:`_NEGATIVE_VALUE`)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE


def _common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-cells", metavar="N", default=None,
                   help="largest map accepted, in cells (default 25000000); raise it for a bigger map")
    p.add_argument("--debug", action="store_true", help="print the traceback of an error")


def build_parser() -> argparse.ArgumentParser:
    parser = SpraypathParser(
        prog="spraypath",
        description="Safe path planning for shotcrete robots in coal-mine tunnels "
        "(adaptive A* + Q-learning + B-spline + DWA).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"spraypath.studio.commands.{name}")
        module.register(sub)
        if name in sub.choices:
            _common_options(sub.choices[name])
    return parser


def parse_max_cells(text: str | None) -> int | None:
    """``--max-cells`` as an int >= 1 (``25000000``, ``25_000_000``); None when absent."""
    if text is None:
        return None
    try:
        n = int(str(text).replace("_", ""))
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"--max-cells must be an integer >= 1 (cells), got {text!r}")
    return n


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    prefix = f"spraypath {args.command}"
    try:
        from spraypath.core.io.limits import cell_limit

        with cell_limit(parse_max_cells(getattr(args, "max_cells", None))):
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("spraypath: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError, LookupError) as exc:
        # ValueError covers core's validation errors, every core.errors.PlanningError (off the map,
        # a blocked start/goal, no room for the footprint) and MapFormatError; OSError a missing file.
        from spraypath.core.io.errors import MapTooLarge

        if debug:
            import traceback

            traceback.print_exc()
        msg = str(exc).replace("\n", " ") or exc.__class__.__name__
        if isinstance(exc, MapTooLarge) and exc.cells > exc.limit:
            msg += " (pass --max-cells N to raise the cap)"
        print(f"{prefix}: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # last resort: a bug or an exhausted resource, never a bare traceback
        if debug:
            import traceback

            traceback.print_exc()
        what = str(exc).replace("\n", " ")
        what = what if len(what) <= 200 else what[:197] + "..."
        hint = "" if debug else "; rerun with --debug for the traceback"
        print(f"{prefix}: internal error: {exc.__class__.__name__}{': ' + what if what else ''}{hint}",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
