"""Errors raised by the map readers and writers in :mod:`core.io`."""

from __future__ import annotations

__all__ = ["MapFormatError", "MapTooLarge"]


class MapFormatError(ValueError):
    """A map or scenario file that cannot be read: the message names the file and what is wrong.

    A subclass of ValueError, so the CLI turns it into a one-line error (exit status 2).
    """


class MapTooLarge(MapFormatError):
    """A map whose size (read from a file header or a generator's parameters) exceeds the cell cap.

    Raised before anything of the size is decoded or allocated (see :mod:`core.io.limits`);
    ``cells`` is the size asked for and ``limit`` the cap in force.
    """

    def __init__(self, message: str, *, cells: int, limit: int) -> None:
        super().__init__(message)
        self.cells = int(cells)
        self.limit = int(limit)
