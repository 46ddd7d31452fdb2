"""The studio's animations and comparison view in a real browser: Debian's Chromium driven by
Playwright (headless, SwiftShader WebGL) against a StudioApp running in this process on a small
roadway map (40 x 25 cells), so the test can read the scene nodes on the server as well as the
pixels in the browser.

Through the page's own controls: start a Q-learning animation and see the agent move, start a DWA
tracking animation and see the robot drive (its node's position on the server changes while it
plays, and the canvas changes), download the run as a standalone HTML page, and run the
comparison view and see two paths. Skipped when
/usr/bin/chromium is missing, except with CI=true, where that fails. Never runs
``playwright install``.
"""

from __future__ import annotations

import time
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest

from tests.browser.kit import ARGS, CHROMIUM
from tests.browser.kit import require_browser as _require_browser

pytestmark = pytest.mark.browser

W, H = 1280, 800




def _wait(cond, timeout_s: float = 60.0, step_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step_s)
    return False


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    _require_browser()
    from spraypath.core.io import save_map
    from spraypath.studio.app import StudioApp
    from tests._anim_maps import small_tunnel

    path = tmp_path_factory.mktemp("anim_browser") / "roadway.npz"
    save_map(small_tunnel(), str(path))
    app = StudioApp(str(path), port=0, autosave=False, verbose=False, plan_on_connect=False)
    yield app
    app.stop()


@pytest.fixture(scope="module")
def page(studio):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        ctx = browser.new_context(viewport={"width": W, "height": H}, accept_downloads=True)
        pg = ctx.new_page()
        pg.goto(studio.url)
        pg.wait_for_selector("canvas", timeout=60_000)
        assert _wait(lambda: studio.sessions and "compare" in next(iter(studio.sessions.values())).extras, 60)
        yield pg
        ctx.close()
        browser.close()


@pytest.fixture(scope="module")
def session(studio, page):
    from spraypath.core.safety.profile import SafetyParams

    s = next(iter(studio.sessions.values()))
    # the paper profile (the Plan tab's Robot section): its cell thresholds give small_tunnel the
    # one unsafe segment the Q-learning animation needs (the robot profile's path keeps 0.5 m)
    s.set_robot(safety=SafetyParams(profile="paper"))
    return s


def _shot(page) -> np.ndarray:
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(page.screenshot(timeout=120_000))).convert("RGB")).astype(np.int32)
    return img[80 : H - 40, 40 : int(W * 0.68)]  # the 3D view, left of the control panel


def _changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.count_nonzero(np.abs(a - b).max(axis=2) > 40))


def _choose(page, current_prefix: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown whose current value starts with ``current_prefix``."""
    page.locator(f"input[value^='{current_prefix}']").first.click()
    page.get_by_role("option", name=option).click()


def _compute_in_page(page, panel, option: str) -> None:
    from spraypath.studio.anim.runs import KINDS

    _choose(page, panel.h.kind.value[:12], option)
    assert _wait(lambda: panel.h.kind.value == option, 10)
    assert option in KINDS.values()
    page.get_by_role("button", name="Compute", exact=True).click()
    assert _wait(lambda: panel.frames is not None and panel.player.playing, 60), panel.h.status.content


def test_qlearning_animation_plays_in_the_page(page, session):
    from spraypath.studio.anim.frames import QLearningFrames

    page.get_by_role("tab", name="Animate").click()
    panel = session.extras["animate"]
    _compute_in_page(page, panel, "Q-learning repair of unsafe segments")
    assert isinstance(panel.frames, QLearningFrames)
    agent = panel.drawer.nodes["agent"]
    seen = set()
    frames = set()
    img0 = _shot(page)

    def record(i: int) -> None:  # every frame the player emits (the drawer moved the agent before us)
        frames.add(i)
        seen.add(tuple(np.round(agent.position, 4)))

    off = panel.player.on_frame(record)
    # a slow screenshot on a loaded machine can let the player reach its last frame first: replay
    if panel.player.at_end or not panel.player.playing:
        panel.player.seek(0)
        panel.player.play()
    end = time.monotonic() + 30  # a deadline, not a timing: exits as soon as seen
    while time.monotonic() < end and (len(frames) < 5 or len(seen) < 2):
        time.sleep(0.15)
        seen.add(tuple(np.round(agent.position, 4)))
    off()
    assert len(frames) >= 5, "the player did not advance"
    assert len(seen) >= 2, "the agent node never moved"
    panel.player.pause()
    # the page follows: the slider shows the server's frame and the canvas has changed
    assert _wait(lambda: page.locator(f"input[value='{panel.player.index}']").count() >= 1, 10)
    assert _changed_pixels(_shot(page), img0) > 100


def test_dwa_animation_drives_the_robot_in_the_page(page, session, tmp_path):
    from spraypath.studio.anim.frames import DwaFrames

    panel = session.extras["animate"]
    page.get_by_role("tab", name="Animate").click()
    _compute_in_page(page, panel, "DWA tracking (moving + unknown obstacle)")
    assert isinstance(panel.frames, DwaFrames)
    res = panel.run.tracking.result
    robot = panel.drawer.robot
    positions = []

    def record(i: int) -> None:  # every frame the player emits (the drawer moved the robot before us)
        positions.append(tuple(np.round(robot.position[:2], 4)))

    unsubscribe = panel.player.on_frame(record)
    if panel.player.at_end:  # a loaded machine may have played it all before we listened
        panel.player.play()
    shots = [_shot(page)]
    end = time.monotonic() + 30  # a deadline: a loaded machine takes seconds per screenshot
    while time.monotonic() < end and (len(set(positions)) < 4 or len(shots) < 3):
        time.sleep(0.5)
        shots.append(_shot(page))
    unsubscribe()
    assert len(set(positions)) >= 3, f"the robot node did not move: {positions}"
    panel.player.pause()
    i = panel.player.index
    time.sleep(0.3)
    assert np.allclose(robot.position[:2], res.trajectory[panel.frames.frame(i).step, 1:3])
    # the canvas shows it: consecutive screenshots differ (the chase camera and the robot move)
    diffs = [_changed_pixels(a, b) for a, b in zip(shots, shots[1:])]
    assert max(diffs) > 500, diffs
    # scrub to the end through the page's own step buttons: the last frame and the goal
    page.get_by_role("button", name=">|", exact=True).click()
    assert _wait(lambda: panel.player.index == panel.player.n_frames - 1, 10)
    assert np.allclose(robot.position[:2], res.trajectory[-1, 1:3])
    # the whole run as a standalone page: a download that embeds viser's client and the recording
    page.get_by_text("Export this run", exact=True).click()
    with page.expect_download(timeout=60_000) as dl:
        page.get_by_role("button", name="Run as standalone HTML (plays offline)").click()
    assert dl.value.suggested_filename.endswith("-dwa-run.html")
    text = Path(dl.value.path()).read_text()
    assert "window.__VISER_EMBED_DATA__=" in text and len(text) > 100_000
    # it plays on its own (embedded recording, no websocket): the picture changes over time
    saved = tmp_path / dl.value.suggested_filename  # the download's own path has no .html suffix
    dl.value.save_as(saved)
    offline = page.context.new_page()
    try:
        offline.goto(saved.as_uri())
        offline.wait_for_selector("canvas", timeout=60_000)
        time.sleep(2.0)
        a = _shot(offline)
        time.sleep(3.0)
        assert _changed_pixels(_shot(offline), a) > 200
    finally:
        offline.close()
    page.get_by_role("button", name="Clear", exact=True).first.click()
    assert _wait(lambda: panel.drawer is None, 10)


def test_comparison_view_shows_two_paths(page, session):
    comp = session.extras["compare"]
    page.get_by_role("tab", name="Compare").click()
    before = _shot(page)
    # untick the third default entry through the page so exactly two run
    cb = comp.h.keys["full"]
    assert cb.value is True
    page.get_by_text("Fused (full)", exact=True).click()
    assert _wait(lambda: cb.value is False, 10)
    assert comp.selected() == ["traditional", "adaptive"]
    page.get_by_role("button", name="Compare", exact=True).click()
    assert _wait(lambda: comp.comparison is not None and len(comp.path_nodes) == 2, 60), comp.h.status.content
    assert _wait(lambda: page.get_by_text("Expanded nodes").count() >= 1, 15)  # the table is on the page
    time.sleep(1.5)
    after = _shot(page)
    # both colours are on the canvas: blue (first column) and orange (second)
    r, g, b = after[..., 0], after[..., 1], after[..., 2]
    blue = int(np.count_nonzero((b > r + 100) & (b > g + 60)))
    orange = int(np.count_nonzero((r > 200) & (g > 100) & (g < 190) & (b < 80)))
    assert blue > 50 and orange > 50, (blue, orange)
    assert _changed_pixels(after, before) > 500
