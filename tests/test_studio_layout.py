"""studio/ is laid out in sub-packages without colliding names, and studio/README.md's layout
table names every module (one row each)."""

from __future__ import annotations

import re
from pathlib import Path

STUDIO = Path(__file__).resolve().parent.parent / "studio"


def _modules() -> list[str]:
    return sorted(p.relative_to(STUDIO).as_posix() for p in STUDIO.rglob("*.py") if "__pycache__" not in p.parts)


def test_layout_table_lists_every_module_once():
    text = (STUDIO / "README.md").read_text()
    rows = re.findall(r"^\| `([^`]+\.py)` \|", text, flags=re.M)
    assert sorted(rows) == _modules(), "studio/README.md's layout table and studio/ differ"


def test_no_module_name_shadows_a_subpackage_module():
    # e.g. a top-level planning.py beside panels/plan.py and commands/plan.py, or compare.py
    # beside panels/compare.py: one stem per module across the studio's packages (the
    # subcommand and its panel share the tab/command name by design: plan, spray, studio)
    top = {p.stem for p in STUDIO.glob("*.py")}
    for sub in ("scene", "anim", "panels", "commands"):
        stems = {p.stem for p in (STUDIO / sub).glob("*.py")} - {"__init__"}
        assert not (top & stems), f"studio/{sub}/ repeats a top-level module name: {sorted(top & stems)}"
    assert not ({p.stem for p in (STUDIO / "anim").glob("*.py")} & {p.stem for p in (STUDIO / "panels").glob("*.py")} - {"__init__"})
