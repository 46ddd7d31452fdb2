"""docs/paper-notes.md's equation map names, for each paper equation, the function that runs it,
as ``file:line`` ``name``; this test keeps every entry true (the name is defined at that line of
that file, and importable from its module).

After moving code, refresh the line numbers with ``python tests/test_equation_map.py --write``.
"""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
NOTES = REPO / "docs" / "paper-notes.md"
START, END = "<!-- equation-map:start -->", "<!-- equation-map:end -->"
REF = re.compile(r"`((?:core|studio)/[\w/]+\.py):(\d+)` `(\w+)`")


def _table(text: str) -> str:
    assert START in text and END in text, "docs/paper-notes.md lost its equation-map markers"
    return text[text.index(START) + len(START):text.index(END)]


def definition_line(path: str, name: str) -> int | None:
    """The line where ``name`` is defined at the top level of ``path`` (def, class or assignment)."""
    rx = re.compile(rf"^(?:@.*\n)*(?:def|class) {name}\b|^{name}\s*(?::[^=]+)?=", re.M)
    src = (REPO / path).read_text()
    m = rx.search(src)
    if m is None:
        return None
    start = m.start() + (m.group(0).rfind("\n") + 1 if m.group(0).startswith("@") else 0)
    return src.count("\n", 0, start) + 1


def _module(path: str):
    mod = path[:-3].replace("/", ".")
    try:
        return importlib.import_module(mod)
    except ModuleNotFoundError:
        return importlib.import_module("spraypath." + mod)


def test_every_equation_has_an_entry():
    table = _table(NOTES.read_text())
    for eq in ("Eq 1-2", "Eq 3-5", "Eq 6", "Eq 7", "Eq 8-10", "Eq 11-12", "Eq 13-14", "Eq 15", "Eq 16-17",
               "Fig 5-6", "Sec 2.3.2", "Sec 2.4", "Sec 4.4", "Fig 1"):
        assert f"| {eq} |" in table, f"the equation map has no row for {eq}"


def test_every_entry_names_a_definition_at_its_line():
    refs = REF.findall(_table(NOTES.read_text()))
    assert len(refs) >= 20
    wrong = []
    for path, line, name in refs:
        at = definition_line(path, name)
        if at is None:
            wrong.append(f"{path}: no top-level {name}")
        elif at != int(line):
            wrong.append(f"{path}:{line} {name} is at line {at}")
        elif not hasattr(_module(path), name):
            wrong.append(f"{path}: {name} is not importable from its module")
    assert not wrong, "; ".join(wrong) + " (run: python tests/test_equation_map.py --write)"


def write() -> None:
    text = NOTES.read_text()
    table = _table(text)

    def fix(m: re.Match) -> str:
        at = definition_line(m.group(1), m.group(3))
        if at is None:
            raise SystemExit(f"{m.group(1)}: no top-level {m.group(3)}")
        return f"`{m.group(1)}:{at}` `{m.group(3)}`"

    NOTES.write_text(text.replace(table, REF.sub(fix, table)))


if __name__ == "__main__":
    if "--write" in sys.argv:
        write()
