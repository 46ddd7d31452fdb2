"""studio.panels.discover: an added panel that fails to import is skipped, one of ours raises."""

from __future__ import annotations

import importlib

import pytest

import spraypath.studio.panels as panels


def test_every_builtin_panel_is_discovered():
    names = {name for _, _, name, _ in panels.discover()}
    assert panels.BUILTIN <= names


def test_a_broken_builtin_panel_raises_and_a_broken_extension_is_skipped(monkeypatch, capsys):
    real = importlib.import_module

    def broken(name, *a, **k):
        if name in ("spraypath.studio.panels.view", "spraypath.studio.panels.ext_fake"):
            raise ImportError(f"cannot import {name}")
        return real(name, *a, **k)

    monkeypatch.setattr(panels.importlib, "import_module", broken)
    with pytest.raises(ImportError, match="spraypath.studio.panels.view"):
        panels.discover()

    class Info:
        def __init__(self, name):
            self.name = name

    mods = [Info(n) for n in ("map", "plan", "ext_fake")]
    monkeypatch.setattr(panels.pkgutil, "iter_modules", lambda path: mods)
    names = [name for _, _, name, _ in panels.discover()]
    assert names == ["map", "plan"]
    assert "cannot import studio.panels.ext_fake" in capsys.readouterr().err
