"""The installed package holds every sub-package and asset (a fresh `pip install .` is not the repo)."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CONFIG = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_python_package_is_installed():
    listed = set(CONFIG["packages"])
    found = {
        ".".join(init.parent.relative_to(REPO).parts)
        for top in ("core", "studio")
        for init in (REPO / top).rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert "core.planners" in found  # the walk sees sub-packages
    assert found - listed == set(), f"packages missing from pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"


def test_every_asset_file_is_installed():
    assert CONFIG["package-dir"]["spraypath_assets"] == "assets"
    patterns = CONFIG["package-data"]["spraypath_assets"]
    files = [p.relative_to(REPO / "assets").as_posix() for p in (REPO / "assets").rglob("*")
             if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts]
    assert "tunnel_default.yaml" in files
    missed = [f for f in files if not any(fnmatch.fnmatch(f, pat) for pat in patterns)]
    assert missed == [], f"asset files no package-data pattern ships: {missed}"
