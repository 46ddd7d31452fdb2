"""The ``spraypath`` console script: one parser, one module per subcommand.

Each module in :mod:`studio.commands` exposes ``register(subparsers)``, which adds its parser and
sets ``func``. Modules import ``core`` (and viser, for ``studio``) lazily inside ``func`` so that
``spraypath --help`` stays fast. Errors a user can cause (a bad map file, a blocked start, a bad
parameter) become one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ("plan", "track", "spray", "convert", "generate", "experiment", "studio")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spraypath",
        description="Safe path planning for shotcrete robots in coal-mine tunnels "
        "(adaptive A* + Q-learning + B-spline + DWA).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"studio.commands.{name}")
        except ModuleNotFoundError as exc:  # a command not written yet must not break the others
            if exc.name == f"studio.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("spraypath: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError, LookupError) as exc:
        # ValueError covers core's validation errors and MapFormatError; OSError a missing file.
        msg = str(exc) or exc.__class__.__name__
        print(f"spraypath {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
