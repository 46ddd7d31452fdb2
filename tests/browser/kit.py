"""What every browser test shares: Debian's Chromium with SwiftShader WebGL, and the check that it
(and Playwright) are there: skipped on a developer machine without them, a failure under CI=true."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu", "--no-sandbox",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
]
"""Chromium flags: software WebGL (SwiftShader) on a machine without a GPU, nothing phoning home."""


def require_browser() -> None:
    """Skip (fail under ``CI=true``) unless Chromium and the playwright package are installed."""
    ci = os.environ.get("CI", "").lower() == "true"
    if not Path(CHROMIUM).exists():
        if ci:
            pytest.fail(f"{CHROMIUM} is missing and CI=true: install Debian's chromium (apt-get install chromium)")
        pytest.skip(f"{CHROMIUM} not found: the browser tests need Debian's chromium package")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        if ci:
            pytest.fail("the playwright package is missing and CI=true")
        pytest.skip("the playwright Python package is not installed")
