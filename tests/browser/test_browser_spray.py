"""The Spray tab in a real browser (Debian's Chromium via Playwright, SwiftShader WebGL) against a
StudioApp in this process on a small roadway map: press Compute in the page, see the metrics and
the coverage colours on the canvas (green/amber/red panels on the walls), and play the animation.
Skipped when /usr/bin/chromium is missing, except with CI=true, where that fails."""

from __future__ import annotations

import time
from io import BytesIO

import numpy as np
import pytest

from tests.browser.kit import ARGS, CHROMIUM
from tests.browser.kit import require_browser as _require_browser
from tests.browser.test_browser_animations import H, W, _wait

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    _require_browser()
    from spraypath.core.io import save_map
    from spraypath.studio.app import StudioApp
    from tests._anim_maps import small_tunnel

    path = tmp_path_factory.mktemp("spray_browser") / "roadway.npz"
    save_map(small_tunnel(), str(path))
    app = StudioApp(str(path), port=0, autosave=False, verbose=False, plan_on_connect=True)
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
        assert _wait(lambda: studio.sessions and "spray" in next(iter(studio.sessions.values())).extras, 60)
        yield pg
        ctx.close()
        browser.close()


def _shot(page) -> np.ndarray:
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(np.int32)
    return img[80 : H - 40, 40 : int(W * 0.68)]


def test_spray_tab_draws_coverage_and_plays(page, studio):
    s = next(iter(studio.sessions.values()))
    assert _wait(lambda: s.plan is not None and s.plan.success, 90)
    panel = s.extras["spray"]
    page.get_by_role("tab", name="Spray").click()
    before = _shot(page)
    page.get_by_role("button", name="Compute", exact=True).click()
    assert _wait(lambda: panel.run is not None, 90), panel.h.status.content
    assert _wait(lambda: page.get_by_text("Coverage (rib length)").count() >= 1, 20)
    time.sleep(2.0)
    after = _shot(page)
    r, g, b = after[..., 0], after[..., 1], after[..., 2]
    green = int(np.count_nonzero((g > r + 50) & (g > b + 30)))
    red = int(np.count_nonzero((r > 160) & (g < 90) & (b < 90)))
    q = panel.run.coverage.quality
    assert (q > 0).any() and green + red > 100, (green, red)
    assert int(np.count_nonzero(np.abs(after - before).max(axis=2) > 40)) > 500
    # play through the page: the server's player advances and the robot node moves
    page.get_by_role("button", name="Play", exact=True).click()
    seen = set()
    end = time.monotonic() + 30  # a deadline, not a timing
    while time.monotonic() < end and len(seen) < 3:
        seen.add(panel.player.index)
        time.sleep(0.2)
    panel.player.pause()
    assert len(seen) >= 3, "the spray animation did not advance"
