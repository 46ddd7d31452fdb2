"""numba's cache follows every edit of the sources a kernel reads, not only of the kernel's own file.

numba keys a cached kernel on its own file (numba#1833 on GitHub), so a module-level table built in
another file is frozen into the cached code. ``core/_numba_cache.py`` keys the whole cache folder
on a hash of the package's sources. These tests run the package from a copy in a temporary folder,
in subprocesses that share one cache folder, as a user's repeated runs would.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from spraypath import core
from spraypath.core import _numba_cache

PKG = Path(core.__file__).resolve().parent  # the core package as imported (installed or in the tree)

# Q-learning's moves (_transitions) read _REQUIRED, built by planners/neighbourhoods.legality_masks.
PROBE = textwrap.dedent(
    """
    import json, numpy as np
    from spraypath.core.safety import qlearning as q
    blocked = np.zeros((5, 5), np.bool_)
    blocked[2, 3] = True          # the cell east of the window's centre
    clear = np.ones((5, 5))
    nxt, _ = q._transitions(blocked, clear, 4, 4, 1.0, 0.0, 0.0, 0.0)
    print(json.dumps({"east_of_centre": int(nxt[2 * 5 + 2, 3]),
                      "hits": int(sum(q._transitions.stats.cache_hits.values())),
                      "cache_dir": str(q._transitions._cache._cache_path)}))
    """
)

TABLE_LINE = "required[m] |= 1 << m  # the target is itself an inner-ring cell"


def _copy_package(dst: Path) -> Path:
    root = dst / "pkg"
    shutil.copytree(PKG, root / "core", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _run(root: Path, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=root, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_kernel_follows_an_edit_of_a_table_in_another_file(tmp_path):
    root = _copy_package(tmp_path)
    cache = tmp_path / "numba-cache"
    first = _run(root, cache)
    assert first["east_of_centre"] == -1  # the move into the obstacle is illegal
    again = _run(root, cache)
    assert again["hits"] > 0, "the second run must load the kernel from the cache, or this test shows nothing"
    assert again["east_of_centre"] == -1

    # edit the table's source (not the kernel's file): the target cell no longer has to be free
    nb = root / "core" / "planners" / "neighbourhoods.py"
    src = nb.read_text()
    assert TABLE_LINE in src, "the probed line of legality_masks moved: update this test"
    nb.write_text(src.replace(TABLE_LINE, "pass  # edited by the cache test"))

    edited = _run(root, cache)
    fresh = _run(root, tmp_path / "empty-cache")  # the oracle: compiled from scratch
    assert fresh["east_of_centre"] == 2 * 5 + 3  # the edited rule lets the move in
    assert edited["east_of_centre"] == fresh["east_of_centre"], "a stale cached kernel ran after the edit"
    assert edited["cache_dir"] != first["cache_dir"]


def test_cache_folder_is_keyed_by_the_sources(tmp_path):
    root = tmp_path / "r"
    (root / "core").mkdir(parents=True)
    (root / "core" / "a.py").write_text("X = 1\n")
    h1 = _numba_cache.source_hash(root)
    assert h1 == _numba_cache.source_hash(root)
    (root / "core" / "a.py").write_text("X = 2\n")
    h2 = _numba_cache.source_hash(root)
    (root / "core" / "b.py").write_text("")
    h3 = _numba_cache.source_hash(root)
    (root / "studio").mkdir()
    (root / "studio" / "c.py").write_text("")
    h4 = _numba_cache.source_hash(root)
    assert len({h1, h2, h3, h4}) == 4


def test_the_running_package_uses_its_keyed_folder():
    import numba

    assert _numba_cache.CACHE_DIR is not None
    assert numba.config.CACHE_DIR == str(_numba_cache.CACHE_DIR)
    assert _numba_cache.CACHE_DIR.name == _numba_cache.PREFIX + _numba_cache.source_hash(PKG.parent)
