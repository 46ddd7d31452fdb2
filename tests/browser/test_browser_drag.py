"""Live dragging in a real browser: press on the goal marker, move the mouse, and the plan drawn on
the canvas changes while the button is still down; release, and the goal is the new cell. Debian's
Chromium via Playwright (headless, SwiftShader), the studio in this process on a small map so the
test reads the session directly. Skipped without Chromium (fails with CI=true)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.browser.kit import ARGS, CHROMIUM
from tests.browser.kit import require_browser as _require_browser
from spraypath.studio.testing import wait_for

pytestmark = pytest.mark.browser
MAP = "random:30x24:0.1:11:2"
"""2 m cells: the default robot (0.4 m) fits through every free cell."""
W, H = 1280, 800





def _shot(page) -> np.ndarray:
    from io import BytesIO

    from PIL import Image

    return np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(np.int32)


def _path_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the drawn A* path (PATH_COLOURS["raw"], strongly blue) left of the panel."""
    reg = img[80 : H - 40, 40 : int(W * 0.70)]
    r, g, b = reg[..., 0], reg[..., 1], reg[..., 2]
    return (b > r + 100) & (b > g + 60)


def test_dragging_the_goal_moves_it_and_the_path_follows_during_the_drag(tmp_path):
    _require_browser()
    from playwright.sync_api import sync_playwright

    from spraypath.studio.app import StudioApp
    from spraypath.studio.scene.geometry import CameraModel

    app = StudioApp(MAP, port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=3.0)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
            page = browser.new_page(viewport={"width": W, "height": H})
            page.goto(app.url)
            page.wait_for_selector("canvas", timeout=60_000)
            s = wait_for(lambda: next(iter(app.sessions.values()), None))
            wait_for(lambda: "ready" in s.extras and s.plan is not None and s.plan.success)
            s.planner = "adaptive"  # the drawn path is then the same kind of line before, during and after
            s.request_plan()
            wait_for(lambda: s.plan.planner == "adaptive")
            g = s.grid
            time.sleep(2.0)
            before = _path_mask(_shot(page))
            assert before.sum() > 100, "no path drawn before the drag"
            cam = CameraModel.from_viser(s.client.camera)
            goal0 = s.goal
            # a free cell several cells from the goal where the robot fits, nearer the map's middle
            target = None
            ys, xs = np.nonzero(~g.occupancy)
            order = np.argsort(np.hypot(xs - (goal0[0] - 8), ys - goal0[1]))
            for i in order:
                c = (int(xs[i]), int(ys[i]))
                try:
                    s.check_endpoint(c, "goal")
                except ValueError:
                    continue
                if c != s.start and abs(c[0] - goal0[0]) + abs(c[1] - goal0[1]) >= 5:
                    target = c
                    break
            assert target is not None

            def screen(xyz):
                (uv,), _ = cam.project(np.array([xyz], dtype=float))
                return float(uv[0] * W), float(uv[1] * H)

            from spraypath.studio.scene.camera import marker_size_m

            m = marker_size_m(g)
            gx, gy = g.cell_to_grid_m(goal0)
            x0, y0 = screen((gx + 0.5 * m, gy, 2.65 * m))  # the middle of the goal's flag (walls may hide its pad)
            x1, y1 = screen((*g.cell_to_grid_m(target), 0.0))
            page.mouse.move(x0, y0)
            page.mouse.down()
            for t in np.linspace(0.0, 1.0, 16)[1:]:
                page.mouse.move(x0 + (x1 - x0) * t, y0 + (y1 - y0) * t)
                time.sleep(0.1)
            # still pressed: the live plan (adaptive A*) goes to the dragged cell, the session's
            # goal has not changed yet
            wait_for(lambda: s.layer.outcome is not None and s.layer.outcome.goal != goal0, timeout=30)
            assert s.goal == goal0
            live_goal = s.layer.outcome.goal
            time.sleep(1.5)
            during = _path_mask(_shot(page))
            changed = int((during != before).sum())
            assert changed > 50, f"the drawn path did not change during the drag ({changed} pixels)"
            page.mouse.up()
            wait_for(lambda: s.goal != goal0, timeout=30)
            assert abs(s.goal[0] - target[0]) <= 1 and abs(s.goal[1] - target[1]) <= 1, (s.goal, target)
            assert abs(live_goal[0] - target[0]) <= 2 and abs(live_goal[1] - target[1]) <= 2
            wait_for(lambda: s.plan is not None and s.plan.goal == s.goal, timeout=60)
            browser.close()
    finally:
        app.stop()
