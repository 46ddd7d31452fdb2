"""Helpers shared by the subcommands (not a subcommand itself; see :mod:`studio.cli`)."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator

__all__ = ["check_out_dir", "nonnegative_int", "cli_warning_text", "print_load_warnings", "InternalError",
           "internal_errors"]


def nonnegative_int(value: int, option: str) -> int:
    """``value`` if it is >= 0, else a ValueError naming ``option`` (e.g. ``--seed``)."""
    if value < 0:
        raise ValueError(f"{option} must be an integer >= 0, got {value}")
    return value


def check_out_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents) and prove it writable now, before any
    long work runs: ValueError naming ``option`` and the folder otherwise. Returns the path."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option} {str(folder)!r}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        import tempfile

        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        reason = exc.strerror or exc.__class__.__name__
        raise ValueError(f"{option} {str(folder)!r}: cannot write there ({reason})") from None
    return folder


def cli_warning_text(warning: object) -> str:
    """A loader warning worded for the command line: a :class:`core.io.MapLoadWarning`'s fact with
    its fix as the command's flag (``pass --unknown-value 205 to read them as unknown``), any other
    warning as its text."""
    fact, fix = getattr(warning, "fact", None), getattr(warning, "fix", None)
    if fact is None:
        return str(warning)
    if not fix:
        return str(fact)
    flag = "--" + str(fix["keyword"]).replace("_", "-")
    return f"{fact}; pass {flag} {fix['value']} {fix['effect']}"


def print_load_warnings(caught: list, command: str) -> None:
    """Print each warning caught while loading a map once, as ``spraypath COMMAND: warning: ...``."""
    import sys

    for text in dict.fromkeys(cli_warning_text(w.message) for w in caught):
        print(f"spraypath {command}: warning: {text}", file=sys.stderr)


class InternalError(RuntimeError):
    """A failure in work that runs after every input was checked: a bug or an exhausted resource,
    not bad input. ``studio.cli`` reports it as an internal error (exit status 1)."""


@contextlib.contextmanager
def internal_errors(what: str) -> Iterator[None]:
    """Inside the block a ValueError or LookupError is not the user's input (that was checked
    before it) but a failure of ``what``: re-raised as :class:`InternalError`, so the CLI exits 1
    with an internal-error line instead of 2 with a bad-input one."""
    try:
        yield
    except (ValueError, LookupError) as exc:
        raise InternalError(f"{what} failed: {exc.__class__.__name__}: {' '.join(str(exc).split())}") from exc
