"""Atomic file writes: a temp file in the target's folder, fsynced, then ``os.replace``d.

A write that fails part-way (a full disk, a killed process, an exception in the code producing
the content) leaves the previous file, if any, exactly as it was and no temp file behind; readers
never see a half-written file. Every ``--out`` of the CLI and every map writer of :mod:`core.io`
goes through this module.

* :func:`atomic_open`: a context manager yielding a binary or text file object; the target is
  replaced when the block ends without an exception.
* :func:`atomic_write_bytes` / :func:`atomic_write_text`: one call for content in memory.
* :func:`atomic_write_many`: several files (a ROS YAML and its PGM) that are all written and
  fsynced before any of them replaces its target.

Temp files are named ``.NAME.XXXXXXXX.tmp`` beside the target and created with mode 0666 less the
umask (as ``open`` would); an existing target's permission bits are kept.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path
from typing import IO, Iterator, Sequence

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "atomic_write_many", "TEMP_SUFFIX"]

TEMP_SUFFIX = ".tmp"
"""Ending of the temp files (``.NAME.XXXXXXXX.tmp``)."""

_fdopen = os.fdopen  # tests replace this to simulate a disk that fills up mid-write


def _temp_for(path: Path) -> tuple[int, Path]:
    """Create a new temp file beside ``path``; ``(fd, temp path)``."""
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}{TEMP_SUFFIX}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
        except FileExistsError:
            continue
        except OSError as exc:  # name the file the user asked for, not our temp name
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        return fd, tmp
    raise FileExistsError(errno.EEXIST, "could not create a unique temp file", str(path))  # pragma: no cover


def _keep_mode(tmp: Path, target: Path) -> None:
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        return
    with contextlib.suppress(OSError):
        os.chmod(tmp, mode)


def _fsync_dir(folder: Path) -> None:
    """Make the rename durable (best effort: some file systems refuse fsync on a directory)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)


class _Pending:
    """One temp file written and fsynced, waiting for :meth:`commit`."""

    def __init__(self, target: Path) -> None:
        self.target = target
        self.fd, self.tmp = _temp_for(target)

    def open(self, mode: str, encoding: str | None, newline: str | None) -> IO:
        fd, self.fd = self.fd, -1
        try:
            if "b" in mode:
                return _fdopen(fd, mode)
            return _fdopen(fd, mode, encoding=encoding or "utf-8", newline=newline)
        except BaseException:
            os.close(fd)
            raise

    @staticmethod
    def sync(fh: IO) -> None:
        fh.flush()
        os.fsync(fh.fileno())

    def commit(self) -> None:
        _keep_mode(self.tmp, self.target)
        os.replace(self.tmp, self.target)

    def discard(self) -> None:
        if self.fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = -1
        _discard(self.tmp)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb", *, encoding: str | None = None,
                newline: str | None = None) -> Iterator[IO]:
    """Open ``path`` for writing atomically: ``mode`` is ``"wb"`` or ``"w"`` (text, UTF-8 default).

    The content goes to a temp file beside ``path``; when the block ends normally the file is
    flushed, fsynced and renamed over ``path``. On any exception (including one from the disk) the
    temp file is removed, ``path`` is left as it was, and the exception propagates.
    """
    if mode not in ("w", "wb", "wt"):
        raise ValueError(f"atomic_open writes whole files: mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    pending = _Pending(target)
    try:
        with pending.open(mode, encoding, newline) as fh:
            yield fh
            pending.sync(fh)
        pending.commit()
    except BaseException:
        pending.discard()
        raise
    _fsync_dir(target.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`); returns the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8",
                      newline: str | None = None) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`); returns the path."""
    with atomic_open(path, "w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return Path(path)


def atomic_write_many(items: Sequence[tuple[str | os.PathLike, bytes]]) -> list[Path]:
    """Write every ``(path, bytes)`` to a fsynced temp file first, then replace the targets in
    order: a failure while writing leaves every target as it was. Returns the paths."""
    pending: list[_Pending] = []
    try:
        for path, data in items:
            p = _Pending(Path(path))
            pending.append(p)
            with p.open("wb", None, None) as fh:
                fh.write(data)
                p.sync(fh)
        for p in pending:
            p.commit()
    except BaseException:
        for p in pending:
            p.discard()
        raise
    for folder in {p.target.parent for p in pending}:
        _fsync_dir(folder)
    return [p.target for p in pending]
