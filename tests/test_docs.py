"""User-facing text: no internal tracker words, and commands that run from a fresh clone."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", REPO / "BENCHMARKS.md", REPO / "SECURITY.md", REPO / "studio" / "README.md",
        REPO / "assets" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
CODE_DIRS = ("core", "studio", "benchmarks", "examples", "assets")

# "issue 6", "issue #2", "Issue #11 §4", "H5": words of the project's tracker, which a reader does
# not have. Another project's public tracker, cited by name ("PythonRobotics issue #379"), is a
# reference and stays.
TRACKER = re.compile(r"(?<!PythonRobotics )(?<!its )\bissue ?#?\d+|§|\bH\d{1,2}(?:'s)?\b", re.IGNORECASE)


def _python_strings(path: Path):
    """Every string constant of a module (docstrings, help texts, GUI labels and hints, messages)."""
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.lineno, node.value


def test_the_pattern_catches_tracker_words_and_spares_citations():
    hits = ["see issue 6", "(issue #2 §1)", "H5's overlays", "Issue #11"]
    spared = ["PythonRobotics issue #379", "H x W cells", "issued commands", "#8884 colour"]
    assert all(TRACKER.search(t) for t in hits)
    assert not any(TRACKER.search(t) for t in spared)


def test_no_tracker_words_in_docs():
    bad = [f"{p.relative_to(REPO)}:{i}: {line.strip()}" for p in DOCS
           for i, line in enumerate(p.read_text().splitlines(), 1) if TRACKER.search(line)]
    assert bad == [], "\n".join(bad)


def test_no_tracker_words_in_docstrings_help_and_gui_strings():
    bad = []
    for d in CODE_DIRS:
        for p in sorted((REPO / d).rglob("*.py")):
            for line, text in _python_strings(p):
                m = TRACKER.search(text)
                if m:
                    bad.append(f"{p.relative_to(REPO)}:{line}: ...{text[max(0, m.start() - 40):m.end() + 20]!r}")
    assert bad == [], "\n".join(bad)


def test_documented_commands_need_no_machine_paths():
    """No absolute interpreter or workspace paths: every command runs from the root of a clone."""
    bad = [f"{p.relative_to(REPO)}:{i}: {line.strip()}" for p in DOCS
           for i, line in enumerate(p.read_text().splitlines(), 1)
           if re.search(r"/work/|/usr/bin/python|/opt/|/home/", line)]
    assert bad == [], "\n".join(bad)


def test_readme_quick_start_uses_bundled_or_generated_maps():
    """The shared benchmark maps are not in a clone: only the example marked for them names them."""
    text = (REPO / "README.md").read_text()
    marked = text.index("With\nthe shared benchmark maps beside the clone")
    blocks = [(m.start(), m.group(1)) for m in re.finditer(r"```bash\n(.*?)```", text, re.S)]
    assert blocks
    for start, body in blocks:
        if "../shared" in body:
            assert start > marked and text.find("```bash", marked) == start, body  # the block right after it


def test_ci_runs_the_readmes_test_command_verbatim_through_the_lock():
    readme = (REPO / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, flags=re.S)
    test_cmd = next(b for b in blocks if "pytest" in b and "venv" in b)
    assert "-r requirements/test.txt" in test_cmd and "--require-hashes" in test_cmd
    assert "ruff check" in test_cmd and "mypy" in test_cmd
    assert test_cmd in (REPO / ".ci" / "run").read_text()
