"""The studio in a real browser: Debian's Chromium driven by Playwright (headless, SwiftShader
WebGL), against ``spraypath studio`` running as a subprocess on a small map.

Checks what a user does first: the page loads and the 3D canvas renders, a click on a cell
toggles it on the server (seen in the autosaved workspace), Plan draws a path, and an export
arrives as a download that parses back. Skipped when /usr/bin/chromium is missing, except with
CI=true, where a missing browser fails. Never runs ``playwright install``.
"""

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
MAP = "random:30x24:0.12:11:2"
"""2 m cells: the 0.4 m robot (the studio's default robot profile) fits through every free cell."""
W, H = 1280, 800




@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    _require_browser()
    ws = tmp_path_factory.mktemp("workspace")
    env = dict(os.environ, SPRAYPATH_STUDIO_INITIAL_PLAN="0", PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "spraypath.studio", "studio", MAP, "--port", "0", "--workspace", str(ws)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    url = None
    lines = []
    end = time.monotonic() + 90
    while time.monotonic() < end and url is None:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        lines.append(line)
        m = re.search(r"spraypath studio: (http://127\.0\.0\.1:\d+)", line)
        if m:
            url = m.group(1)
    if url is None:
        proc.kill()
        pytest.fail("studio did not start:\n" + "".join(lines))
    yield {"url": url, "ws": ws, "proc": proc}
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture(scope="module")
def page(studio):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        ctx = browser.new_context(viewport={"width": W, "height": H}, accept_downloads=True)
        pg = ctx.new_page()
        pg.goto(studio["url"])
        pg.wait_for_selector("canvas", timeout=60_000)
        yield pg
        ctx.close()
        browser.close()


def _state(ws: Path, timeout=30.0, pred=lambda d: True) -> dict:
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        for f in ws.glob("*/state.json"):
            try:
                d = json.loads(f.read_text())
            except (OSError, ValueError):
                continue
            last = d
            if pred(d):
                return d
        time.sleep(0.2)
    raise AssertionError(f"workspace state never matched; last: {last}")


def _shot(page) -> np.ndarray:
    from io import BytesIO

    from PIL import Image

    return np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(np.int32)


def _scene_region(img: np.ndarray) -> np.ndarray:
    return img[80 : H - 40, 40 : int(W * 0.70)]  # left of the control panel, below the notifications


def _path_pixels(img: np.ndarray) -> int:
    # The A* polyline is the only strongly blue thing in the scene (PATH_COLOURS["raw"]; the
    # renderer shades it, so match the hue, not the exact colour).
    reg = _scene_region(img)
    r, g, b = reg[..., 0], reg[..., 1], reg[..., 2]
    return int(np.count_nonzero((b > r + 100) & (b > g + 60)))


def test_page_loads_and_canvas_renders(page, studio):
    _state(studio["ws"])  # the tab's session was created and autosaved
    time.sleep(3.0)
    img = _scene_region(_shot(page))
    colours = len(np.unique(img.reshape(-1, 3) // 8, axis=0))
    assert img.std() > 12 and colours > 40, f"canvas looks blank (std {img.std():.1f}, {colours} colours)"


def test_plan_draws_a_path(page, studio):
    assert _path_pixels(_shot(page)) < 20  # nothing planned yet (SPRAYPATH_STUDIO_INITIAL_PLAN=0)
    page.get_by_role("button", name="Plan", exact=True).click()
    st = _state(studio["ws"], pred=lambda s: s.get("plan") and s["plan"]["count"] >= 1)
    assert st["plan"]["success"], st["plan"]
    end = time.monotonic() + 20
    n = 0
    while time.monotonic() < end:
        time.sleep(1.0)
        n = _path_pixels(_shot(page))
        if n > 100:
            break
    assert n > 100, f"no path drawn on the canvas ({n} path-coloured pixels)"


def test_click_on_a_cell_toggles_it_on_the_server(page, studio):
    from spraypath.core.io import load_map
    from spraypath.studio.scene.geometry import CameraModel, matrix_to_quat, ray_to_cell
    from spraypath.studio.scene.camera import _look_rotation, auto_wall_height_m, camera_pose_for

    grid = load_map(MAP)
    before = _state(studio["ws"])
    pos, look = camera_pose_for(grid, "oblique", aspect=W / H)
    cam = CameraModel(matrix_to_quat(_look_rotation(pos, look)), tuple(pos), 1.309, W / H)
    h = auto_wall_height_m(grid)
    # a free cell near the middle whose floor the camera sees (no wall in front of it)
    ys, xs = np.nonzero(~grid.occupancy)
    order = np.argsort((xs - grid.width * 0.4) ** 2 + (ys - grid.height * 0.5) ** 2)
    for i in order:
        cell = (int(xs[i]), int(ys[i]))
        if cell in (tuple(before["start"]), tuple(before["goal"])):
            continue
        centre = np.array([*grid.cell_to_grid_m(cell), 0.0])
        (u, v), _ = cam.project(centre[None])[0][0], None
        o, d = cam.ray((u, v))
        if ray_to_cell(grid, o, d, wall_height_m=h) == cell:
            break
    page.mouse.click(u * W, v * H)
    after = _state(studio["ws"], pred=lambda s: s["obstacle_cells"] == before["obstacle_cells"] + 1)
    # re-plan on edit: a new plan follows the toggle
    _state(studio["ws"], pred=lambda s: s.get("plan") and s["plan"]["count"] > before["plan"]["count"])
    from spraypath.core.io import load_map as _lm

    sdir = next(studio["ws"].glob("*/state.json")).parent
    saved = _lm(sdir / json.loads((sdir / "state.json").read_text())["map_file"])
    assert saved.occupancy[cell[1], cell[0]], f"cell {cell} was not toggled"
    assert after["revision"] > before["revision"]


def test_export_download_arrives_and_parses(page, studio):
    from spraypath.core.export import read_path_csv, read_path_ros_yaml

    st = _state(studio["ws"], pred=lambda s: s.get("plan") and s["plan"]["success"])
    page.get_by_role("tab", name="Export").click()
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Path as CSV").click()
    text = Path(dl.value.path()).read_text()
    assert dl.value.suggested_filename.endswith("-path.csv")
    pts = read_path_csv(text)
    assert len(pts) == st["plan"]["final_points"] and len(pts) >= 2
    with page.expect_download(timeout=30_000) as dl2:
        page.get_by_role("button", name="Path as ROS nav_msgs/Path YAML").click()
    np.testing.assert_allclose(read_path_ros_yaml(Path(dl2.value.path()).read_text()), pts, atol=1e-5)
