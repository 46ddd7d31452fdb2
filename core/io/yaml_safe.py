"""YAML that cannot explode: a safe loader that refuses anchors and aliases.

An alias "bomb" (a few hundred bytes of nested ``&a [*b, *b, ...]``) expands to billions of nodes
and hangs any loader that follows aliases. No file spraypath reads (map_server YAML, parameter
files) needs them, so they are refused with one line naming the file.
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["load_yaml_text"]


class _NoAliasLoader(yaml.SafeLoader):
    def compose_node(self, parent, index):  # type: ignore[override]
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.YAMLError(f"YAML aliases are not accepted (line {event.start_mark.line + 1})")
        event = self.peek_event()
        if getattr(event, "anchor", None):
            raise yaml.YAMLError(f"YAML anchors are not accepted (line {event.start_mark.line + 1})")
        return super().compose_node(parent, index)


def load_yaml_text(text: str, *, source: str) -> Any:
    """Parse ``text`` with the safe loader, refusing anchors/aliases; ValueError naming ``source``."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        msg = " ".join(str(exc).split())
        raise ValueError(f"{source}: not valid YAML ({msg})") from None
