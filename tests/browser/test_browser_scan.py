"""A 3-D scan in a real browser (Debian's Chromium via Playwright, SwiftShader WebGL) against a
StudioApp in this process opened on the bundled scan (``assets/roadway_scan.ply``, 23,000 faces):
the Scan tab draws the scan coloured by shotcrete thickness (blue shades on the canvas), the page's
*Colour by* dropdown switches it to coverage quality once the plan's coverage is in (green and
amber replace the blues on the canvas), and *Show* switches to the grid (the scan's nodes hidden,
the grid's walls back). Skipped when /usr/bin/chromium is missing, except with CI=true."""

from __future__ import annotations

import time
from io import BytesIO

import numpy as np
import pytest

from tests.browser.kit import ARGS, CHROMIUM
from tests.browser.kit import require_browser as _require_browser
from tests.browser.test_browser_animations import H, W, _choose, _wait

pytestmark = pytest.mark.browser

REPO = __import__("pathlib").Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def studio():
    _require_browser()
    from spraypath.studio.app import StudioApp

    app = StudioApp(str(REPO / "assets" / "roadway_scan.ply"), port=0, autosave=False, verbose=False, plan_on_connect=True)
    yield app
    app.stop()


@pytest.fixture(scope="module")
def page(studio):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        ctx = browser.new_context(viewport={"width": W, "height": H})
        pg = ctx.new_page()
        pg.goto(studio.url)
        pg.wait_for_selector("canvas", timeout=60_000)
        assert _wait(lambda: studio.sessions and "scan" in next(iter(studio.sessions.values())).extras, 60)
        yield pg
        ctx.close()
        browser.close()


def _shot(page) -> np.ndarray:
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(np.int32)
    return img[80 : H - 40, 40 : int(W * 0.68)]  # the 3D view, left of the control panel


def _blue(img: np.ndarray) -> int:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.count_nonzero((b > r + 50) & (b > g + 15)))


def _green_amber(img: np.ndarray) -> int:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    green = (g > r + 50) & (g > b + 30)
    amber = (r > 150) & (g > 100) & (b < 80) & (r > g)
    return int(np.count_nonzero(green | amber))


def test_the_scan_is_drawn_coloured_and_switches_modes_and_views(page, studio):
    s = next(iter(studio.sessions.values()))
    panel = s.extras["scan"]
    assert panel.doc is not None and panel.doc.label == "roadway_scan.ply"
    assert _wait(lambda: "thickness" in panel.layer.drawn, 90), panel.status.content
    assert _wait(lambda: s.view.walls is False, 30) and panel.layer.root.visible  # the scan view: the grid's walls off
    page.get_by_role("tab", name="Scan").click()
    time.sleep(3.0)  # SwiftShader draws a frame in about a second on a busy machine
    thick = _shot(page)
    assert _blue(thick) > 2000, _blue(thick)
    # the page's dropdown: coverage quality, once the plan's coverage of the scan is in
    assert _wait(lambda: s.plan is not None and s.plan.success, 120)
    assert _wait(lambda: "quality" in panel.layer.drawn, 180), panel.status.content
    _choose(page, "Shotcrete", "Coverage quality")
    assert _wait(lambda: panel.layer.mode == "quality", 20)
    assert _wait(lambda: page.get_by_text("uncovered").count() >= 1, 20)  # the legend, once the page has it
    time.sleep(3.0)
    qual = _shot(page)
    assert _green_amber(qual) > 2000 and _green_amber(qual) > 4 * _green_amber(thick), (_green_amber(qual), _green_amber(thick))
    assert _blue(qual) < _blue(thick) / 4, (_blue(qual), _blue(thick))
    # the drawn colours are the coverage's classes: good and fair on the ribs and roof, grey on the floor
    cols = {tuple(c) for c in panel.layer.colours()}
    assert (46, 184, 92) in cols and (120, 114, 106) in cols
    # Show the grid: the scan hidden, the grid's walls back
    _choose(page, "The scan", "The grid (sliced from the scan)")
    assert _wait(lambda: s.view.walls is True and not panel.layer.root.visible, 20)
    time.sleep(3.0)
    grid = _shot(page)
    assert _green_amber(grid) < _green_amber(qual) / 4
    assert int(np.count_nonzero(np.abs(grid - qual).max(axis=2) > 40)) > 2000
