"""Errors raised by the map readers and writers in :mod:`core.io`."""

from __future__ import annotations

__all__ = ["MapFormatError", "MapTooLarge", "MapLoadWarning"]


from ..errors import MapFormatError as MapFormatError  # defined beside the other named errors (no cycle)
from ..errors import MapTooLarge as MapTooLarge


class MapLoadWarning(UserWarning):
    """A map that loaded but probably not as meant, with the load option that would change it.

    ``fact`` says what was found, without advice; ``fix`` is None or ``{"keyword": name,
    "value": v, "effect": text}``: passing ``name=v`` to :func:`core.io.load_map` (or the entry
    point's own form of that option) does ``effect``. ``str()`` words the advice for Python
    callers (``pass unknown_value=205 to load_map ...``); the command line and the studio word it
    for their own flag or switch from the same fields. Loaders also keep ``fact`` in
    ``meta["warnings"]`` and ``fix`` at the same index of ``meta["warning_fixes"]``.
    """

    def __init__(self, fact: str, *, fix: dict | None = None) -> None:
        self.fact = str(fact)
        self.fix = dict(fix) if fix else None
        super().__init__(self.python_text())

    def python_text(self) -> str:
        if not self.fix:
            return self.fact
        return f"{self.fact}; pass {self.fix['keyword']}={self.fix['value']!r} to core.io.load_map {self.fix['effect']}"

    def __str__(self) -> str:
        return self.python_text()
