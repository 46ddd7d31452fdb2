"""Take the README's studio screenshot: ``spraypath studio`` on the bundled map, in headless Chromium.

Starts the studio from this checkout on a free port, opens it in Debian's ``/usr/bin/chromium``
(software WebGL), waits for the first plan to be drawn, opens the Plan tab and saves the page.

Run: ``python docs/screenshot.py [--out docs/studio.png] [--map MAP] [--tab TAB] [--click BUTTON] [--wait 40]``;
the Spray view: ``--out docs/studio-spray.png --tab Spray --click Compute``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ARGS = [
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu", "--no-sandbox",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "studio.png"))
    ap.add_argument("--map", default=None, help="map to open (default: the bundled roadway map)")
    ap.add_argument("--tab", default="Plan", help="GUI tab to open before the shot")
    ap.add_argument("--click", default=None, help="a button of that tab to press before the shot (e.g. Compute)")
    ap.add_argument("--wait", type=float, default=40.0, help="seconds to let software WebGL draw")
    args = ap.parse_args()

    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as ws:
        cmd = [sys.executable, "-m", "spraypath.studio", "studio", "--port", "0", "--workspace", ws]
        if args.map:
            cmd.insert(4, args.map)
        proc = subprocess.Popen(cmd, cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1"),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            url = None
            while url is None:
                line = proc.stdout.readline()
                if not line and proc.poll() is not None:
                    sys.exit("the studio did not start")
                m = re.search(r"(http://127\.0\.0\.1:\d+)", line)
                url = m.group(1) if m else None
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
                page = browser.new_page(viewport={"width": 1600, "height": 1000})
                page.goto(url)
                time.sleep(args.wait)
                # Software WebGL makes viser show a warning toast; it is not part of the picture.
                for close in page.locator("[class*=Notification] button").all():
                    close.click()
                if args.tab:
                    page.get_by_role("tab", name=args.tab, exact=True).click()
                    time.sleep(5)
                if args.click:
                    page.get_by_role("button", name=args.click, exact=True).click()
                    time.sleep(args.wait / 2)
                page.screenshot(path=args.out)
                browser.close()
            print(f"wrote {args.out}")
        finally:
            proc.terminate()
            proc.wait(10)


if __name__ == "__main__":
    main()
