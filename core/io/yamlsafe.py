"""The one YAML reader for files a user or a browser tab hands us (ROS map YAML, parameter files).

:func:`load_yaml` is ``yaml.safe_load`` with three changes:

* **No aliases.** ``*name`` references are refused with one line naming where, so a "billion
  laughs" document (a few hundred bytes whose anchors nest aliases to 10^9 nodes) cannot make a
  reader, a ``repr`` in an error message or a metadata writer run forever. Anchors alone are
  harmless and accepted; merge keys (``<<: *base``) are aliases and refused.
* **Bounded size and depth.** Text over :data:`MAX_YAML_BYTES` or nested deeper than
  :data:`MAX_DEPTH` is refused instead of exhausting memory or the stack.
* **Numbers as map_server reads them.** PyYAML follows YAML 1.1, where a float needs a dot, so
  ``resolution: 1e-3`` or ``1e-300`` would be the *string* "1e-3"; map_server (yaml-cpp,
  ``as<double>()``) reads them as numbers. Here any plain scalar of the YAML 1.2 core float form
  (``[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?``) is a float, integers stay ints.

Errors are :class:`YAMLRefused` (a ``ValueError``) with a message naming the source.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

__all__ = ["load_yaml", "YAMLRefused", "SafeNoAliasLoader", "MAX_YAML_BYTES", "MAX_DEPTH"]

MAX_YAML_BYTES = 16 * 1024 * 1024
"""Largest YAML text read [bytes] (a map YAML is a few hundred bytes; metadata a few KB)."""
MAX_DEPTH = 100
"""Deepest nesting of lists/mappings accepted."""


class YAMLRefused(ValueError):
    """A YAML document that is not valid or not acceptable (aliases, too large, too deep)."""


class SafeNoAliasLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that raises on alias events, limits nesting and reads ``1e-3`` as a float."""

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):  # noqa: D102 - PyYAML's Composer hook
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"YAML aliases (*{event.anchor}) are not accepted", event.start_mark
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


SafeNoAliasLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$"),
    list("-+.0123456789"),
)


def load_yaml(text: str | bytes, *, source: object = "YAML") -> Any:
    """Parse one YAML document safely (see the module docstring); YAMLRefused names ``source``."""
    size = len(text)
    if size > MAX_YAML_BYTES:
        raise YAMLRefused(f"{source}: YAML of {size:,} bytes is larger than the {MAX_YAML_BYTES:,} accepted")
    try:
        loader = SafeNoAliasLoader(text)
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        where = ""
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            where = f" at line {mark.line + 1}, column {mark.column + 1}"
        problem = getattr(exc, "problem", None) or exc.__class__.__name__
        raise YAMLRefused(f"{source}: not valid YAML{where}: {problem}") from None
    except RecursionError:  # pragma: no cover - MAX_DEPTH stops nesting long before the stack
        raise YAMLRefused(f"{source}: YAML nested too deeply") from None
