"""The robot's view in a real browser: on a small SLAM-style map with unexplored space, the unknown
layer and the robot's footprint ribbon are drawn on the canvas (turning each off in the View tab
removes its pixels). Debian's Chromium via Playwright, headless SwiftShader; skipped without it."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.browser.kit import ARGS, CHROMIUM
from tests.browser.kit import require_browser as _require_browser

pytestmark = pytest.mark.browser
REPO = Path(__file__).resolve().parents[2]
W, H = 1280, 800




def _write_map(d: Path) -> Path:
    """50 x 30 cells at 0.1 m: walls round, a wall at x = 20 with a 0.9 m door (the robot's
    centre keeps 0.45 m there: below radius + margin, so the ribbon turns red), and an unexplored
    block (grey 205, read as unknown by free_thresh 0.196) east of the door."""
    from PIL import Image

    px = np.full((30, 50), 254, np.uint8)  # rows top-down, as in a PGM
    px[0, :] = px[-1, :] = px[:, 0] = px[:, -1] = 0
    px[:, 20] = 0
    px[11:20, 20] = 254
    px[4:25, 36:48] = 205
    Image.fromarray(px).save(d / "slam.pgm")
    (d / "slam.yaml").write_text("image: slam.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                 "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n")
    return d / "slam.yaml"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    _require_browser()
    ws = tmp_path_factory.mktemp("workspace")
    mp = _write_map(tmp_path_factory.mktemp("map"))
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    env.pop("SPRAYPATH_STUDIO_INITIAL_PLAN", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "spraypath.studio", "studio", str(mp), "--port", "0", "--workspace", str(ws)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    url, lines = None, []
    end = time.monotonic() + 90
    while time.monotonic() < end and url is None:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        lines.append(line)
        m = re.search(r"spraypath studio: (http://127\.0\.0\.1:\d+)", line)
        url = m.group(1) if m else None
    if url is None:
        proc.kill()
        pytest.fail("studio did not start:\n" + "".join(lines))
    yield {"url": url, "ws": ws}
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _state(ws: Path, pred, timeout=60.0) -> dict:
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        for f in ws.glob("*/state.json"):
            try:
                last = json.loads(f.read_text())
            except (OSError, ValueError):
                continue
            if pred(last):
                return last
        time.sleep(0.2)
    raise AssertionError(f"workspace state never matched; last: {last}")


def _shot(page) -> np.ndarray:
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(np.int32)
    return img[80 : H - 40, 40 : int(W * 0.70)]  # the scene, left of the panel, below the toasts


def _toggle(page, ws: Path, label: str, key: str, value: bool) -> None:
    box = page.locator(f"xpath=//*[normalize-space(text())='{label}']/ancestor::*[.//input[@type='checkbox']][1]"
                       "//input[@type='checkbox']").first
    box.click(force=True)
    _state(ws, lambda s: s["settings"]["view"].get(key) is value)
    time.sleep(2.5)  # let software WebGL draw the change


def test_unknown_layer_and_footprint_ribbon_render(studio):
    from playwright.sync_api import sync_playwright

    from spraypath.studio.scene.layers import UNKNOWN_RGBA

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": W, "height": H})
            page.goto(studio["url"])
            page.wait_for_selector("canvas", timeout=60_000)
            st = _state(studio["ws"], lambda s: s.get("plan") and s["plan"]["count"] >= 1)
            assert st["plan"]["success"], st["plan"]
            time.sleep(6.0)
            for close in page.locator("[class*=Notification] button").all():
                try:
                    close.click(timeout=1000)
                except Exception:
                    pass
            page.get_by_role("tab", name="View").click()
            time.sleep(1.0)
            full = _shot(page)
            unk = np.array(UNKNOWN_RGBA[:3])
            n_unknown = int(np.count_nonzero(np.abs(full - unk).max(axis=2) <= 6))
            assert n_unknown > 2000, f"the unknown layer is not on the canvas ({n_unknown} pixels of its colour)"
            _toggle(page, studio["ws"], "Unknown space (flat, dim)", "unknown", False)
            no_unk = _shot(page)
            left = int(np.count_nonzero(np.abs(no_unk - unk).max(axis=2) <= 6))
            assert left < 0.1 * n_unknown, (n_unknown, left)
            # the ribbon: red in the 0.9 m door, and it covers a band along the path
            def reddish(im: np.ndarray) -> int:
                return int(np.count_nonzero((im[..., 0] > im[..., 1] + 70) & (im[..., 0] > im[..., 2] + 70)))

            red_on = reddish(no_unk)
            _toggle(page, studio["ws"], "Robot footprint (red: < radius + margin)", "footprint", False)
            no_fp = _shot(page)
            changed = int(np.count_nonzero(np.abs(no_fp - no_unk).max(axis=2) > 12))
            assert changed > 1500, f"turning the footprint off changed only {changed} pixels"
            assert red_on > reddish(no_fp) + 50, (red_on, reddish(no_fp))
        finally:
            browser.close()
