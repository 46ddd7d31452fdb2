"""Locate bundled files in ``assets/`` both in a source checkout and in an installed wheel."""

from __future__ import annotations

from pathlib import Path

__all__ = ["asset_path", "assets_dir", "DEFAULT_MAP"]

DEFAULT_MAP = "tunnel_default.yaml"
"""File name of the bundled default coal-mine roadway map (ROS YAML + PGM)."""


def assets_dir() -> Path:
    """The folder holding the bundled assets."""
    here = Path(__file__).resolve().parent.parent / "assets"
    if (here / "__init__.py").exists():
        return here
    import importlib.resources

    return Path(str(importlib.resources.files("spraypath.assets")))


def asset_path(name: str) -> Path:
    """Path of a bundled asset; FileNotFoundError naming it if it is missing."""
    p = assets_dir() / name
    if not p.exists():
        raise FileNotFoundError(f"bundled asset {name!r} not found in {assets_dir()}")
    return p
