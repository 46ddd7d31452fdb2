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
        "spraypath." + ".".join(init.parent.relative_to(REPO).parts)
        for top in ("core", "studio")
        for init in (REPO / top).rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert "spraypath.core.planners" in found  # the walk sees sub-packages
    assert found - listed == set(), f"packages missing from pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"


def test_every_asset_file_is_installed():
    assert CONFIG["package-dir"]["spraypath"] == "."  # the root is the package: assets/ is spraypath.assets
    patterns = CONFIG["package-data"]["spraypath.assets"]
    files = [p.relative_to(REPO / "assets").as_posix() for p in (REPO / "assets").rglob("*")
             if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts]
    assert "tunnel_default.yaml" in files
    missed = [f for f in files if not any(fnmatch.fnmatch(f, pat) for pat in patterns)]
    assert missed == [], f"asset files no package-data pattern ships: {missed}"


def test_the_wheel_installs_spraypath_only_no_top_level_core_or_studio(tmp_path):
    """Build the wheel, install it into a fresh folder, and look at what a user gets."""
    import subprocess
    import sys
    import zipfile

    wheels = tmp_path / "wheels"
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                          "-w", str(wheels), str(REPO)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    (wheel,) = wheels.glob("spraypath-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        tops = {n.split("/")[0] for n in zf.namelist()}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"spraypath"}, tops
    site = tmp_path / "site"
    out = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    installed = {p.name for p in site.iterdir() if not p.name.endswith(".dist-info") and p.name != "bin"}
    assert installed == {"spraypath"}, installed
    assert not (site / "core").exists() and not (site / "studio").exists()
    for part in ("core/api.py", "studio/cli.py", "assets/tunnel_default.yaml", "py.typed", "__init__.py"):
        assert (site / "spraypath" / part).is_file(), part
    probe = ("import spraypath, importlib.util as u; "
             "assert u.find_spec('core') is None and u.find_spec('studio') is None; "
             "print(sorted(n for n in ('load_map', 'plan', 'track', 'spray') if callable(getattr(spraypath, n))))")
    run = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env={"PYTHONPATH": str(site), "PATH": ""},
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "['load_map', 'plan', 'spray', 'track']"
