"""Benchmark: the studio on big maps in headless Chromium, and live re-planning while dragging.

One run, four parts (a real ``StudioApp`` on 127.0.0.1 in this process):

1. **First frame in Chromium** (Debian's ``/usr/bin/chromium``, headless, SwiftShader WebGL, via
   Playwright) of random maps at 10% obstacles, seed 1: 200 x 200 (the peer), 2000 x 2000 and
   4000 x 4000 (after one unreported warm-up tab on a small map). WebGL is instrumented in the page (draw calls and texture uploads counted per
   animation frame); the first frame is the first one that draws at least as many objects as the
   server sent obstacle chunks, after at least as many texture uploads as it sent flat chunks,
   timed from navigation start (``performance.now()``) after ``gl.finish()`` (the frame is drawn,
   not only issued), and the time until a screenshot taken right after it returns. ``--blocks-peer`` adds the 2000 x 2000
   map drawn the old way (every chunk 3D blocks, LOD off), which took 30 s to 3 min.
2. **4000 x 4000 in the browser**: the first plan (the fused pipeline, in a child process) from
   the tab opening until the session holds it; frames per second the page renders afterwards;
   clicks on the canvas (toggle mode) until the server applied the edit; the camera moved close
   to the start until the chunks near it are 3D blocks.
3. **One edit on a big map** (headless tab, ``studio.testing.FakeClient``): what a toggle sends on
   2000 x 2000 and 4000 x 4000, median of 8, and which scene nodes it names.
4. **Live dragging** on 200 x 200 (random 10%, seed 1): the goal dragged cell by cell through
   viser's drag messages at 20 Hz (viser's own throttle of pointer moves) and 60 Hz for 4 s each;
   re-plans per second that reach the tab (a new ``/sp/plan/raw`` path received), the latency from
   a pointer move to its path, how many requests were dropped as stale, and the fused pipeline's
   re-plan after release. Target >= 10 re-plans per second.

Run: ``python benchmarks/bench_studio_big.py`` (3 to 6 minutes; ``--quick`` skips 4000 x 4000).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath.studio.app import StudioApp  # noqa: E402
from spraypath.studio.testing import FakeClient  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu", "--no-sandbox",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
]
W, H = 1280, 800

INSTRUMENT = """
(() => {
  const S = window.__sp = {draws: 0, tex: 0, frames: []};
  const wrap = (proto, name, key) => {
    const f = proto[name];
    if (!f) return;
    proto[name] = function (...a) { S[key]++; S.gl = this; return f.apply(this, a); };
  };
  for (const C of [window.WebGLRenderingContext, window.WebGL2RenderingContext]) {
    if (!C) continue;
    for (const n of ["drawElements", "drawArrays", "drawElementsInstanced", "drawArraysInstanced"]) wrap(C.prototype, n, "draws");
    for (const n of ["texImage2D", "texSubImage2D", "texStorage2D"]) wrap(C.prototype, n, "tex");
  }
  let last = 0;
  const tick = () => {
    const d = S.draws - last;
    if (d > 0 && S.gl) S.gl.finish();  // wait until the GPU process (SwiftShader) has drawn it
    last = S.draws;
    if (d > 0) S.frames.push([performance.now(), d, S.tex, Date.now()]);
    if (S.frames.length > 4000) S.frames.splice(0, 2000);
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
})();
"""


def wait_for(pred, timeout=60.0, step=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return None


def first_session(app):
    return wait_for(lambda: next(iter(app.sessions.values()), None), 120)


# ---------------------------------------------------------------------- 1, 2: Chromium
def browser_first_frame(pw, spec: str, ws: Path, *, blocks: bool = False, then=None, timeout_s: float = 240.0) -> dict:
    """Open ``spec`` in a new Chromium and time its first full frame; ``then(page, app, s, out)``
    runs more measurements on the open page."""
    import spraypath.studio.scene.layers as scene_mod
    from spraypath.studio.scene.lod import LodParams

    t0 = time.perf_counter()
    patched: Any = scene_mod  # Any: its LodParams class is swapped for a factory during this run
    orig = scene_mod.LodParams
    if blocks:
        patched.LodParams = lambda: LodParams(block_budget=10**12)
    app = StudioApp(spec, port=0, workspace=ws, verbose=False, session_lookup_timeout_s=2.0)
    load_s = time.perf_counter() - t0
    out: dict = {"spec": spec, "load_s": load_s, "blocks": blocks, "ws": ws}
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
    try:
        page = browser.new_page(viewport={"width": W, "height": H})
        page.add_init_script(INSTRUMENT)
        t_nav = time.time()
        page.goto(app.url)
        s = first_session(app)
        wait_for(lambda: "ready" in s.extras, 120)
        out["tab_ready_s"] = s.extras["ready"] - t_nav
        lay = s.layer
        n_blocks, n_flat = len(lay.chunk_keys), len(lay.flat_chunk_keys)
        out.update(blocks_n=n_blocks, flat_n=n_flat, chunk=lay.chunk_size)
        need = n_blocks + n_flat + 1  # the chunks and the floor

        def done():
            fr = page.evaluate("window.__sp ? window.__sp.frames.filter(f => f[1] >= %d && f[2] >= %d).slice(0, 1) : []" % (need, n_flat))
            return fr[0] if fr else None

        end = time.monotonic() + timeout_s
        hit = None
        while hit is None and time.monotonic() < end:
            hit = done()
            if hit is None:
                time.sleep(0.25)
        out["first_frame_s"] = hit[0] / 1e3 if hit else float("nan")
        out["first_frame_draws"] = hit[1] if hit else 0
        try:
            page.screenshot(path=str(ws / "first-frame.png"), timeout=300_000)
            out["screenshot_s"] = time.time() - t_nav
        except Exception:
            out["screenshot_s"] = float("nan")
        if then is not None and hit is not None:
            then(page, app, s, out)
    finally:
        browser.close()
        app.stop()
        patched.LodParams = orig
    return out


def fps(page, seconds: float = 5.0) -> float:
    a = page.evaluate("window.__sp.frames.length ? window.__sp.frames[window.__sp.frames.length - 1][0] : 0")
    time.sleep(seconds)
    fr = page.evaluate("window.__sp.frames.filter(f => f[0] > %f).map(f => f[0])" % a)
    if len(fr) < 2:
        return len(fr) / seconds
    return (len(fr) - 1) / ((fr[-1] - fr[0]) / 1e3)


def big_map_session(page, app, s, out) -> None:
    """4000 x 4000: first plan, frame rate, clicks, camera close to the start."""
    wait_for(lambda: s.plan is not None, 600)
    out["plan_s"] = (s.plan.elapsed_s if s.plan is not None else float("nan"))
    out["plan_ok"] = bool(s.plan is not None and s.plan.success)
    out["plan_ready_s"] = time.time() - s.extras["ready"]
    out["fps_idle"] = fps(page, 5.0)
    # clicks on the canvas: the server's toggle of the cell under the pointer
    s.auto_replan = False
    lat, arrive = [], []
    rng = np.random.default_rng(3)
    seen: list[float] = []
    orig = app.handle_click

    def handle_click(*a, **k):  # when the click reaches the server's edit thread
        seen.append(time.perf_counter())
        return orig(*a, **k)

    app.handle_click = handle_click
    for _ in range(5):
        u, v = rng.uniform(0.3, 0.6), rng.uniform(0.35, 0.65)
        n0, k0 = len(s.history_labels), len(seen)
        t0 = time.perf_counter()
        page.mouse.click(u * W, v * H)
        if wait_for(lambda: len(s.history_labels) > n0, 20):
            lat.append(time.perf_counter() - t0)
            if len(seen) > k0:
                arrive.append(seen[k0] - t0)
        time.sleep(0.3)
    app.handle_click = orig
    out["click_ms"] = [1e3 * x for x in lat]
    out["click_arrive_ms"] = [1e3 * x for x in arrive]
    out["fps_after_edits"] = fps(page, 4.0)
    out["edited_blocks"] = len(s.layer.chunk_keys)
    # the camera close to the start: the chunks near it become 3D blocks
    x, y = s.grid.cell_to_grid_m(s.start)
    t0 = time.perf_counter()
    s.client.camera.position = (float(x) + 10.0, float(y) - 25.0, 20.0)
    s.client.camera.look_at = (float(x) + 20.0, float(y) + 10.0, 0.0)
    cs = s.layer.chunk_size
    key = (s.start[0] // cs, s.start[1] // cs)
    got = wait_for(lambda: s.layer.chunk_representation(key) == "blocks", 60)
    out["zoom_blocks_s"] = time.perf_counter() - t0 if got else float("nan")
    out["zoom_blocks_n"] = len(s.layer.chunk_keys)
    out["fps_close"] = fps(page, 4.0)
    page.screenshot(path=str(out["ws"] / "close.png"))


# ---------------------------------------------------------------------- 3: one edit
def edit_bytes(spec: str, ws: Path, n: int = 8) -> dict:
    app = StudioApp(spec, port=0, workspace=ws, verbose=False, session_lookup_timeout_s=1.0, plan_on_connect=False)
    c = FakeClient(app.port)
    try:
        s = first_session(app)
        wait_for(lambda: "ready" in s.extras, 120)
        s.auto_replan = False
        c.wait_quiet(1.0, timeout_s=60)
        rng = np.random.default_rng(11)
        sizes, names = [], set()
        for _ in range(n):
            while True:
                cell = (int(rng.integers(0, s.grid.width)), int(rng.integers(0, s.grid.height)))
                if not s.grid.occupancy[cell[1], cell[0]] and cell not in (s.start, s.goal):
                    break
            mark, k = c.mark(), len(c.named)
            c.click_cell(s.grid, cell)
            wait_for(lambda: s.grid.occupancy[cell[1], cell[0]], 10)
            c.wait_quiet(0.3, since=mark)
            sizes.append(c.bytes_since(mark))
            names |= {nm for _, _, nm in c.named[k:] if nm.startswith("/sp/walls")}
        return {"spec": spec, "median_kib": statistics.median(sizes) / 1024, "max_kib": max(sizes) / 1024, "names": names,
                "chunk": s.layer.chunk_size, "n": n}
    finally:
        c.close()
        app.stop()


# ---------------------------------------------------------------------- 4: live dragging
def drawn(s) -> None:
    """Wait until the session's plan is drawn (the scene layer holds it and its lock is free)."""
    wait_for(lambda: s.plan is not None and s.layer.outcome is s.plan, 60)
    with s.layer.lock:
        pass


def live_drag(spec: str, ws: Path, rates=(20.0, 60.0), seconds: float = 4.0) -> list[dict]:
    app = StudioApp(spec, port=0, workspace=ws, verbose=False, session_lookup_timeout_s=1.0)
    c = FakeClient(app.port)
    res = []
    try:
        s = first_session(app)
        wait_for(lambda: "ready" in s.extras and s.plan is not None, 120)
        s.worker.wait_idle(60)
        drawn(s)
        c.wait_quiet(0.5)
        g = s.grid
        owner = str(s.client.client_id)
        wm, hm = g.size_m
        cam = (g.origin[0] + wm / 2, g.origin[1] - 0.3 * hm, 0.8 * max(wm, hm))
        c.send_camera(position=cam)
        live = s.extras["live"]
        # the goal's way: cells where the robot may stand, on a loop round the map's upper right
        cells: list[tuple[int, int]] = []
        for t in np.linspace(0, 2 * np.pi, 400, endpoint=False):
            cell = (int(g.width * (0.7 + 0.2 * np.cos(t))), int(g.height * (0.7 + 0.2 * np.sin(t))))
            try:
                s.check_endpoint(cell, "goal")
            except ValueError:
                continue
            if cell != s.start and (not cells or cells[-1] != cell):
                cells.append(cell)
        for rate in rates:
            st0 = dict(vars(live.stats))
            k = len(c.named)
            goal0 = s.goal
            c.drag("/sp/goal", "start", (*g.cell_to_grid_m(goal0), 0.0), owner=owner)
            t_start = time.monotonic()
            i = 0
            while time.monotonic() - t_start < seconds:
                cell = cells[i % len(cells)]
                i += 1
                c.drag("/sp/goal", "update", (*g.cell_to_grid_m(cell), 0.0), owner=owner)
                time.sleep(max(0.0, t_start + i / rate - time.monotonic()))
            t_end = time.monotonic()
            live.wait_idle(10)
            arrivals = [t for t, typ, nm in c.named[k:] if nm == "/sp/plan/raw" and typ == "LineSegmentsMessage" and t <= t_end + 0.05]
            st = {key: getattr(live.stats, key) - st0[key] for key in st0}
            t_rel = time.monotonic()
            pl0 = s.plan_count
            c.drag("/sp/goal", "end", (*g.cell_to_grid_m(cells[(i - 1) % len(cells)]), 0.0), owner=owner)
            wait_for(lambda: s.plan_count > pl0 and s.plan.goal == s.goal, 60)
            release_ms = 1e3 * (time.monotonic() - t_rel)
            drawn(s)
            release_drawn_ms = 1e3 * (time.monotonic() - t_rel)
            res.append({
                "rate": rate, "sent": i, "received": len(arrivals), "per_s": len(arrivals) / (t_end - t_start),
                "stats": st, "release_ms": release_ms, "release_planner": s.plan.planner if s.plan else None,
                "release_plan_ms": 1e3 * s.plan.elapsed_s if s.plan else float("nan"), "release_drawn_ms": release_drawn_ms,
            })
            c.wait_quiet(0.5)
        # pointer move -> its path at the tab, one move at a time (no drops): median latency
        lat = []
        c.drag("/sp/goal", "start", (*g.cell_to_grid_m(s.goal), 0.0), owner=owner)
        for cell in cells[:: max(1, len(cells) // 20)][:20]:
            k = len(c.named)
            t0 = time.monotonic()
            c.drag("/sp/goal", "update", (*g.cell_to_grid_m(cell), 0.0), owner=owner)
            got = wait_for(lambda: [t for t, typ, nm in c.named[k:] if nm == "/sp/plan/raw"], 5, 0.001)
            if got:
                lat.append(1e3 * (got[0] - t0))
            live.wait_idle(5)
        c.drag("/sp/goal", "end", (*g.cell_to_grid_m(s.goal), 0.0), owner=owner)
        res.append({"latency_ms": lat})
        s.worker.wait_idle(60)
    finally:
        c.close()
        app.stop()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip 4000 x 4000")
    ap.add_argument("--blocks-peer", action="store_true", help="also the 2000 x 2000 map drawn all in blocks (LOD off; minutes)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-studio-big-"))
    from playwright.sync_api import sync_playwright

    print("## 1. first frame in headless Chromium (SwiftShader), random maps at 10%, seed 1")
    print("| map | server load [s] | tab ready [s] | chunks: blocks / flat (side) | first frame [s] | draw calls in it | screenshot back [s] |")
    print("|---|---|---|---|---|---|---|")
    rows: list[tuple[str, bool, Callable[..., None] | None]] = [("random:200:0.1:1", False, None),
                                                                ("random:2000:0.1:1", False, None)]
    if not args.quick:
        rows.append(("random:4000:0.1:1", False, big_map_session))
    if args.blocks_peer:
        rows.append(("random:2000:0.1:1", True, None))
    big = None
    with sync_playwright() as pw:
        browser_first_frame(pw, "random:30x24:0.1:1", tmp / "warm-up")  # imports, compiled kernels, browser cache: not reported
        for spec, blocks, then in rows:
            r = browser_first_frame(pw, spec, tmp / f"{spec.replace(':', '_')}{'-blocks' if blocks else ''}", blocks=blocks, then=then,
                                    timeout_s=300.0 if blocks else 240.0)
            print(f"| {spec}{' (all blocks, LOD off)' if blocks else ''} | {r['load_s']:.2f} | {r['tab_ready_s']:.2f} | "
                  f"{r['blocks_n']} / {r['flat_n']} ({r['chunk']}) | {r['first_frame_s']:.2f} | {r['first_frame_draws']} | {r['screenshot_s']:.1f} |", flush=True)
            if then is not None:
                big = r
    if big is not None:
        print("\n## 2. 4000 x 4000 in the browser")
        print(f"first plan ({'found' if big.get('plan_ok') else 'failed'}): {big.get('plan_s', float('nan')):.1f} s planning, "
              f"held by the session {big.get('plan_ready_s', float('nan')):.1f} s after the tab was ready")
        print(f"frames per second: {big.get('fps_idle', 0):.1f} idle (whole map in view), {big.get('fps_after_edits', 0):.1f} after 5 edits, "
              f"{big.get('fps_close', 0):.1f} with the camera close to the start")
        cm = big.get("click_ms", [])
        print(f"click on the canvas -> the server applied the toggle: {len(cm)} of 5, median {statistics.median(cm) if cm else float('nan'):.0f} ms, "
              f"max {max(cm) if cm else float('nan'):.0f} ms, of which browser -> server edit thread median "
              f"{statistics.median(big['click_arrive_ms']) if big.get('click_arrive_ms') else float('nan'):.0f} ms; "
              f"blocks chunks after the edits {big.get('edited_blocks')}")
        print(f"camera close to the start -> its chunk is blocks after {big.get('zoom_blocks_s', float('nan')):.2f} s "
              f"({big.get('zoom_blocks_n')} chunks as blocks then)")

    print("\n## 3. one toggle on a big map (headless tab), median of 8")
    print("| map | chunk side | median [KiB] | max [KiB] | scene nodes named |")
    print("|---|---|---|---|---|")
    for spec in ("random:2000:0.1:1",) + (() if args.quick else ("random:4000:0.1:1",)):
        e = edit_bytes(spec, tmp / f"edit-{spec.replace(':', '_')}")
        kinds = sorted({nm.split("/")[2] for nm in e["names"]})
        print(f"| {spec} | {e['chunk']} | {e['median_kib']:.1f} | {e['max_kib']:.1f} | {len(e['names'])} names under {', '.join('/sp/' + k for k in kinds)} for {e['n']} edits |")

    print("\n## 4. live dragging of the goal, random:200:0.1:1, adaptive A* follows")
    res = live_drag("random:200:0.1:1", tmp / "live")
    print("| pointer moves [Hz] | moves sent | re-plans received by the tab | per second | dropped as stale | planned | refused | release: session holds the re-plan [ms] (planner, planning) | release: re-plan drawn [ms] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in res[:-1]:
        st = r["stats"]
        print(f"| {r['rate']:.0f} | {r['sent']} | {r['received']} | {r['per_s']:.1f} | {st['dropped']} | {st['planned']} | {st['refused']} | "
              f"{r['release_ms']:.0f} ({r['release_planner']}, {r['release_plan_ms']:.0f} ms) | {r['release_drawn_ms']:.0f} |")
    lat = res[-1]["latency_ms"]
    if lat:
        print(f"pointer move -> its path at the tab (one at a time): median {statistics.median(lat):.1f} ms, max {max(lat):.1f} ms ({len(lat)} moves); target >= 10 re-plans/s")
    print(f"\nscreenshots in {tmp}")


if __name__ == "__main__":
    main()
