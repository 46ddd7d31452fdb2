"""numba's on-disk cache in a folder keyed by a hash of spraypath's own sources.

numba keys a cached kernel on the kernel's own file only (its path and modification time; see
numba#1833 on GitHub). A kernel that reads a module-level table built in another file (``_REQUIRED`` in
:mod:`core.safety.qlearning` comes from :func:`core.planners.neighbourhoods.legality_masks`) freezes
that table into its cached machine code, and after an edit of the other file the cache still
returns the old moves. So every kernel of spraypath is cached in a folder named after a SHA-256 of
every ``.py`` file of the package (``core/`` and ``studio/``): any edit of any source gives a new
folder, and numba compiles afresh there. Old folders are pruned, the newest few kept.

Where: ``$NUMBA_CACHE_DIR/spraypath-<hash>`` when the user set ``NUMBA_CACHE_DIR``, else
``$XDG_CACHE_HOME/spraypath/numba/spraypath-<hash>`` (``~/.cache/...``). The folder is written to
``numba.config.CACHE_DIR`` and to the environment, so that worker processes (the process pool, the
studio's plan child) share it. This runs when :mod:`core` is imported, before any kernel module is:
numba picks a kernel's cache folder when the kernel is decorated.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

PREFIX = "spraypath-"
KEEP = 4
"""Cache folders kept beside the one in use (the newest by modification time)."""
STALE_S = 3600.0
"""A folder beyond the newest :data:`KEEP` goes only once unused this long (another install may use it)."""

_PACKAGE_DIRS = ("core", "studio")


def source_hash(root: Path) -> str:
    """SHA-256 (16 hex digits) over the relative path and bytes of every ``.py`` file below
    ``root/core`` and ``root/studio``, in sorted order."""
    h = hashlib.sha256()
    for name in _PACKAGE_DIRS:
        base = root / name
        if not base.is_dir():
            continue
        for f in sorted(base.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(b"\0")
            h.update(f.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:16]


def _base_dir(current: str) -> Path:
    if current:
        p = Path(current)
        # a parent process of ours already keyed it: its base is the folder above
        return p.parent if p.name.startswith(PREFIX) else p
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "spraypath" / "numba"


def _prune(base: Path, keep: Path) -> None:
    try:
        old = [d for d in base.iterdir() if d.is_dir() and d.name.startswith(PREFIX) and d != keep]
        old.sort(key=lambda d: d.stat().st_mtime, reverse=True)
        now = time.time()
        for d in old[KEEP:]:
            if now - d.stat().st_mtime > STALE_S:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


def configure() -> Path | None:
    """Point numba's cache at the folder for these sources; idempotent. None if it cannot be made
    (then numba falls back to its own locators, which are keyed per file)."""
    root = Path(__file__).resolve().parent.parent
    key = PREFIX + source_hash(root)
    current = os.environ.get("NUMBA_CACHE_DIR", "")
    if current and Path(current).name == key:
        folder = Path(current)
    else:
        base = _base_dir(current)
        folder = base / key
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    try:
        import numba

        numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]  # numba.config makes its settings through globals(): mypy cannot see them
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    _prune(folder.parent, folder)
    try:
        os.utime(folder)
    except OSError:
        pass
    return folder


CACHE_DIR = configure()
"""The folder numba caches spraypath's kernels in (None: numba's own per-file default)."""
