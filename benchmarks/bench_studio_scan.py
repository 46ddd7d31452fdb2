"""Benchmark: the first frame of a 40 m roadway scan in the studio, in headless Chromium.

Cases (each a binary PLY in a survey frame, :mod:`core.scan.synthetic`, seed 1):

* ``bundled``: ``assets/roadway_scan.ply`` (20 m, 23,000 faces): the peer, small enough to draw whole;
* ``mesh40``: the synthetic 40 m roadway at 8 cm (~241,000 faces), drawn decimated
  (:func:`core.scan.display.decimate`, at most :data:`studio.scanfiles.DRAW_FACES` triangles);
* ``cloud40``: 1 M points sampled on the same roadway (a point cloud: its tube mesh is drawn);
* ``mesh40-whole``: ``mesh40`` drawn undecimated (the peer of the decimation).

Each run: Debian's ``/usr/bin/chromium`` (headless, SwiftShader WebGL, via Playwright) is started,
then the clock starts, a ``StudioApp`` opens the scan as ``spraypath studio SCAN`` does (load, floor
and axis, grid, surface; the drawing mesh and the thickness begin at once on a thread), and the page
is opened on it. WebGL is instrumented in the page: the index count of every ``drawElements`` call is
recorded per animation frame (after ``gl.finish()``: drawn, not only issued). The scan's first
frame is the first that draws every class mesh of the thickness colouring (the server knows their
index counts). Reported: the server's open [s], the first frame from navigation [s], and the total
from the start of the clock [s] (target < 10 s for the 40 m scan), medians of ``--repeats`` runs,
the cases interleaved; one unreported warm-up run first (numba kernels, Chromium's caches). The
load average is printed before and after.

Run: ``python benchmarks/bench_studio_scan.py [--repeats 3] [--quick]`` (``--quick``: one run, no
undecimated peer).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath.core.scan import synthetic as syn  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu", "--no-sandbox",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
]
W, H = 1280, 800

INSTRUMENT = """
(() => {
  const S = window.__sp = {counts: [], frames: []};
  for (const C of [window.WebGLRenderingContext, window.WebGL2RenderingContext]) {
    if (!C) continue;
    const f = C.prototype.drawElements;
    C.prototype.drawElements = function (mode, count, type, offset) {
      S.counts.push(count); S.gl = this; return f.apply(this, arguments);
    };
  }
  const tick = () => {
    if (S.counts.length && S.gl) {
      S.gl.finish();  // wait until SwiftShader has drawn it
      S.frames.push([performance.now(), S.counts.slice(0, 400)]);
      if (S.frames.length > 300) S.frames.splice(0, 150);
    }
    S.counts = [];
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
})();
"""


def wait_for(pred, timeout=120.0, step=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return None


def make_scans(folder: Path) -> dict[str, Path]:
    s = syn.synthetic_roadway(length_m=40.0, station_m=0.08, profile_step_m=0.08, seed=1)
    pose = {"tilt_deg": 2.0, "yaw_deg": 25.0, "offset_m": (105.0, 42.0, -3.0)}
    out = {"bundled": REPO / "assets" / "roadway_scan.ply"}
    out["mesh40"] = folder / "roadway40.ply"
    out["mesh40"].write_bytes(syn.ply_bytes(syn.transform(s.vertices, **pose), s.faces))  # type: ignore[arg-type]
    cloud = syn.sample_cloud(s, count=1_000_000, seed=2)
    out["cloud40"] = folder / "roadway40-cloud.ply"
    out["cloud40"].write_bytes(syn.ply_bytes(syn.transform(cloud, **pose)))  # type: ignore[arg-type]
    out["mesh40-whole"] = out["mesh40"]
    return out


def one_run(pw, case: str, path: Path, ws: Path) -> dict:
    import spraypath.studio.scanfiles as sf
    from spraypath.studio.app import StudioApp

    orig = sf.DRAW_FACES
    if case.endswith("-whole"):
        sf.DRAW_FACES = 10**9
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
    app = None
    try:
        page = browser.new_page(viewport={"width": W, "height": H})
        page.add_init_script(INSTRUMENT)
        t0 = time.perf_counter()
        app = StudioApp(str(path), port=0, workspace=ws, verbose=False, session_lookup_timeout_s=1.0)
        open_s = time.perf_counter() - t0
        nav = time.perf_counter()
        page.goto(app.url)
        s = wait_for(lambda: next(iter(app.sessions.values()), None))
        panel = wait_for(lambda: s.extras.get("scan"))
        wait_for(lambda: "thickness" in panel.layer.drawn, 180)
        server_drawn_s = time.perf_counter() - t0
        mesh = panel.doc.draw_mesh()
        need = [3 * n for n in panel.layer.class_faces["thickness"]]

        def hit():
            frames = page.evaluate("window.__sp ? window.__sp.frames : []")
            for t_ms, counts in frames:
                have = list(counts)
                ok = True
                for n in need:
                    if n in have:
                        have.remove(n)
                    else:
                        ok = False
                        break
                if ok:
                    return t_ms
            return None

        t_ms = wait_for(hit, 240, 0.1)
        first_s = (t_ms / 1e3) if t_ms is not None else float("nan")
        return {"case": case, "open_s": open_s, "server_drawn_s": server_drawn_s, "first_frame_nav_s": first_s,
                "total_s": (nav - t0) + first_s, "drawn": mesh.n_faces, "faces": panel.doc.prepared.surface.n_faces,
                "scan": panel.doc.prepared.scan.describe()}
    finally:
        browser.close()
        if app is not None:
            app.stop()
        sf.DRAW_FACES = orig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one run each, no undecimated peer")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    tmp = Path(tempfile.mkdtemp(prefix="bench-studio-scan-"))
    scans = make_scans(tmp)
    cases = ["bundled", "mesh40", "cloud40"] + ([] if args.quick else ["mesh40-whole"])
    repeats = 1 if args.quick else args.repeats
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())} (on {os.cpu_count()} cores)", flush=True)
    res: dict[str, list[dict]] = {c: [] for c in cases}
    with sync_playwright() as pw:
        one_run(pw, "bundled", scans["bundled"], tmp / "ws-warm")  # warm-up: kernels, Chromium
        for r in range(repeats):
            for c in cases:
                out = one_run(pw, c, scans[c], tmp / f"ws-{c}-{r}")
                res[c].append(out)
                print(f"  {c} run {r + 1}: open {out['open_s']:.2f} s, first frame {out['first_frame_nav_s']:.2f} s "
                      f"after navigation, total {out['total_s']:.2f} s", flush=True)
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print()
    print("| case | scan | surface faces | drawn triangles | open [s] | server drawn [s] | first frame after navigation [s] | total [s] |")
    print("|---|---|---|---|---|---|---|---|")
    med = {}
    for c in cases:
        rs = res[c]
        m = {k: statistics.median(r[k] for r in rs) for k in ("open_s", "server_drawn_s", "first_frame_nav_s", "total_s")}
        med[c] = m
        print(f"| `{c}` | {rs[0]['scan']} | {rs[0]['faces']:,} | {rs[0]['drawn']:,} | {m['open_s']:.2f} | "
              f"{m['server_drawn_s']:.2f} | {m['first_frame_nav_s']:.2f} | **{m['total_s']:.2f}** |")
    print()
    for c in ("mesh40", "cloud40"):
        print(f"{c}: total {med[c]['total_s']:.2f} s (target < 10 s: {'met' if med[c]['total_s'] < 10 else 'NOT met'}), "
              f"{med[c]['total_s'] / med['bundled']['total_s']:.2f}x the bundled scan")
    if "mesh40-whole" in med:
        print(f"mesh40 undecimated: total {med['mesh40-whole']['total_s']:.2f} s "
              f"({med['mesh40-whole']['total_s'] / med['mesh40']['total_s']:.2f}x the decimated drawing)")


if __name__ == "__main__":
    main()
