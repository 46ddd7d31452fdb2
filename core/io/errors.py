"""Errors raised by the map readers and writers in :mod:`core.io`."""

from __future__ import annotations

__all__ = ["MapFormatError"]


class MapFormatError(ValueError):
    """A map or scenario file that cannot be read: the message names the file and what is wrong.

    A subclass of ValueError, so the CLI turns it into a one-line error (exit status 2).
    """
