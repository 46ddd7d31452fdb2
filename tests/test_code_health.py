"""Code health of ``core/``: no module longer than :data:`MAX_LINES` lines, no import cycle.

The import graph has one node per module of a package (a package is its ``__init__.py``) and an
edge ``a -> b`` for every import of ``b`` in ``a`` that can run:

* imports at module level **and** inside functions count (one inside a function is still a
  dependency, only a later one; a cycle through it is a layering fault even if it happens to load);
  imports under ``if TYPE_CHECKING:`` do not (they never run);
* ``from p import n`` is an edge to the module ``p.n`` when there is one (``from . import _kernel``
  imports the submodule, not the package's names), else to ``p``; relative imports are resolved
  against the importing module's package;
* importing ``p.q.r`` also runs the ``__init__`` of ``p`` and ``p.q``, so those are edges too,
  except to the importing module's own packages, which are already being imported when it runs
  (an explicit ``from p import name`` of one of them is still an edge to it).

A cycle is a strongly connected component of more than one module (Tarjan's algorithm).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "core"
MAX_LINES = 900
"""Longest module allowed in ``core/`` [lines]."""


@dataclass(frozen=True)
class Edge:
    """One import: ``source`` imports ``target`` at ``line``; ``in_function`` when inside a def."""

    source: str
    target: str
    line: int
    in_function: bool


def _modules(root: Path, package: str) -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is_package) for every ``.py`` below ``root / package``."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.Module):
    """``(node, in_function)`` for every import statement that can run."""
    stack: list[tuple[ast.AST, bool]] = [(tree, False)]
    while stack:
        node, in_fn = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, in_fn
            elif isinstance(child, ast.If) and _is_type_checking(child.test):
                stack.extend((c, in_fn) for c in child.orelse)  # the body never runs
            else:
                stack.append((child, in_fn or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))))


def import_edges(root: Path, package: str) -> list[Edge]:
    """Every import edge between the modules of ``package`` (below ``root``), as the module doc says."""
    mods = _modules(root, package)

    def resolve(name: str) -> str | None:  # the innermost module of the package that ``name`` names
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges = []
    for mod, (path, is_pkg) in mods.items():
        own_pkg = mod if is_pkg else mod.rpartition(".")[0]
        ancestors = {".".join(mod.split(".")[:i]) for i in range(1, mod.count(".") + 1)}
        for node, in_fn in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                named = [a.name for a in node.names]
            else:
                if node.level:
                    base = own_pkg.split(".")[: len(own_pkg.split(".")) - (node.level - 1)]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                named = [f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src for a in node.names]
            for full in named:
                if full != package and not full.startswith(package + "."):
                    continue
                target = resolve(full)
                if target is None:
                    continue
                parts = target.split(".")
                implied = [".".join(parts[:i]) for i in range(1, len(parts))]
                for t in [target] + [p for p in implied if p not in ancestors]:
                    if t != mod:
                        edges.append(Edge(mod, t, node.lineno, in_fn))
    return edges


def import_cycles(edges: list[Edge]) -> list[list[str]]:
    """The strongly connected components of more than one module, each sorted (Tarjan, iterative)."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out = []
    for root_node in sorted(graph):
        if root_node in index:
            continue
        work = [(root_node, iter(sorted(graph[root_node])))]
        index[root_node] = low[root_node] = len(index)
        stack.append(root_node)
        on_stack.add(root_node)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on_stack.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def _describe(cycles: list[list[str]], edges: list[Edge]) -> str:
    lines = []
    for comp in cycles:
        lines.append("cycle: " + ", ".join(comp))
        members = set(comp)
        for e in sorted({e for e in edges if e.source in members and e.target in members},
                        key=lambda e: (e.source, e.line, e.target)):
            where = "in a function" if e.in_function else "at module level"
            lines.append(f"  {e.source} -> {e.target} (line {e.line}, {where})")
    return "\n".join(lines)


@pytest.mark.parametrize("counted", ["module level", "module level and functions"])
def test_core_has_no_import_cycle(counted):
    edges = [e for e in import_edges(ROOT, "core") if counted != "module level" or not e.in_function]
    assert len({e.source for e in edges}) > 40, "the checker found almost no imports: it is broken"
    cycles = import_cycles(edges)
    assert not cycles, "import cycles in core/ (imports counted: " + counted + "):\n" + _describe(cycles, edges)


def test_no_core_module_is_longer_than_the_limit():
    too_long = {}
    for path in sorted(CORE.rglob("*.py")):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES:
            too_long[str(path.relative_to(ROOT))] = n
    assert not too_long, f"modules over {MAX_LINES} lines (split them by concern): {too_long}"


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


def test_the_checker_finds_the_cycles_it_should_and_no_others(tmp_path):
    """On a small package: a cycle through a function-level import and through a package's
    ``__init__``; no cycle from ``from . import sub``, from a TYPE_CHECKING import or from a
    submodule importing a sibling."""
    _write(tmp_path, {
        "pkg/__init__.py": "from .a import A\nfrom .sub import S\n",
        "pkg/a.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .b import B\nA = 1\n",
        "pkg/b.py": "from .a import A\n\ndef f():\n    from .c import C\n    return C\n",
        "pkg/c.py": "from . import b\nC = 2\n",
        "pkg/sub/__init__.py": "from .x import X as S\n",
        "pkg/sub/x.py": "from . import y\nX = 3\n",
        "pkg/sub/y.py": "Y = 4\n",
        "pkg/d.py": "from .sub.y import Y\n",
        "pkg/sub/z.py": "from ..d import Y\n",
    })
    edges = import_edges(tmp_path, "pkg")
    pairs = {(e.source, e.target) for e in edges}
    assert ("pkg.a", "pkg.b") not in pairs  # TYPE_CHECKING only
    assert ("pkg.sub.x", "pkg.sub.y") in pairs and ("pkg.sub.x", "pkg.sub") not in pairs
    assert ("pkg.d", "pkg.sub") in pairs  # importing pkg.sub.y runs pkg/sub/__init__.py
    assert import_cycles([e for e in edges if not e.in_function]) == []
    assert import_cycles(edges) == [["pkg.b", "pkg.c"]]
    # d imports pkg.sub.y, which imports nothing; but that runs pkg/sub/__init__.py, whose x imports d
    _write(tmp_path, {"pkg/sub/x.py": "from ..d import Y\nX = 3\n"})
    got = import_cycles([e for e in import_edges(tmp_path, "pkg") if not e.in_function])
    assert got == [["pkg.d", "pkg.sub", "pkg.sub.x"]]
