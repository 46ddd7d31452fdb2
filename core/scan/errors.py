"""Errors raised by the scan readers and the scan pipeline (:mod:`core.scan`)."""

from __future__ import annotations

__all__ = ["ScanFormatError", "ScanTooLarge"]


class ScanFormatError(ValueError):
    """A scan file (mesh or point cloud) that cannot be read or used: the message names the file
    and what is wrong, in one line.

    A subclass of ValueError (as :class:`core.io.errors.MapFormatError`), so the CLI turns it into
    a one-line error with exit status 2.
    """


class ScanTooLarge(ScanFormatError):
    """A scan whose file size, or whose vertex or face count declared in its header, exceeds the
    cap in force (:class:`core.scan.headers.ScanLimits`); raised before the body is read."""

    def __init__(self, message: str, *, what: str, value: int, limit: int) -> None:
        super().__init__(message)
        self.what = what
        self.value = int(value)
        self.limit = int(limit)
