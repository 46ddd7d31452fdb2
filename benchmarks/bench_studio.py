"""Benchmark: what the studio sends over the websocket, and how fast an edit becomes a new plan.

A real ``StudioApp`` on 127.0.0.1 (ephemeral port) and a headless tab (``studio.testing.
FakeClient``, viser's own wire protocol; every byte counted as received, i.e. zstd-compressed
msgpack plus raw binary buffers, exactly what a browser downloads):

1. **Initial scene** of a 200 x 200 map (the paper's random map, 10% and 20% obstacles, seed 1):
   bytes until the tab is quiet, split into scene messages and GUI messages, with the plan drawn.
   Peer: the same obstacles as one batched mesh with one box instance per cell (no chunks, no
   merging), encoded the way viser encodes it.
2. **One toggle** on those maps: bytes sent for a click that flips one free cell (re-plan off),
   median and max of 20 toggles at random free cells, and the worst case for a 32 x 32 chunk (a
   checkerboard, where no two cells merge). Peer: re-sending every obstacle (the naive layout).
3. **Toggle to new plan** on 200 x 200 / 10% (re-plan on, each planner): wall time from sending
   the click until the session has drawn and announced the plan of the edited map (its path,
   markers and panels; the footprint texture follows off that path, timed apart): 2 x
   ``--toggles`` clicks, every other one planned by the peer, interleaved click by click: the
   same studio planning on a thread in its own process (``run_plan``, as before every plan ran in
   a child). Medians of each mode's clicks. Target < 150 ms.
4. **2000 x 2000** (random, 10%): load + scene build time on the server, bytes, first plan.

Run: ``python benchmarks/bench_studio.py`` (about a minute; ``--quick`` skips 2000 x 2000).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath.studio.app import StudioApp  # noqa: E402
from spraypath.studio.testing import FakeClient  # noqa: E402


def wire_bytes(messages) -> int:
    """Bytes of one websocket frame holding ``messages``, as viser's producer encodes it."""
    import msgspec
    import zstandard

    bufs: list = []
    ser = tuple(m.as_serializable_dict(bufs) for m in messages)
    inner = msgspec.msgpack.encode({"messages": ser, "timestampSec": 0.0, "binaryBufferLengths": tuple(b.nbytes for b in bufs)})
    comp = zstandard.ZstdCompressor(level=1).compress(inner)
    n = 16 + len(comp)
    for b in bufs:
        n = (n + 7) // 8 * 8 + b.nbytes
    return n


def naive_obstacle_bytes(grid) -> int:
    """The peer: every obstacle cell one box instance of one batched mesh (what a toggle re-sends too)."""
    from viser import _messages

    from spraypath.studio.scene.meshing import unit_box

    ys, xs = np.nonzero(grid.occupancy)
    n = len(xs)
    v, f = unit_box()
    pos = np.column_stack([grid.cell_to_grid_m(np.stack([xs, ys], 1)), np.zeros(n)]).astype(np.float32)
    msg = _messages.BatchedMeshesMessage(
        name="/naive",
        props=_messages.BatchedMeshesProps(
            vertices=v, faces=f, batched_wxyzs=np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)),
            batched_positions=pos, batched_scales=np.full((n, 3), grid.resolution, np.float32),
            batched_colors=np.full((n, 3), 120, np.uint8), wireframe=False, opacity=None, flat_shading=True,
            side="front", material="standard", lod="off", cast_shadow=False, receive_shadow=False,
            batched_opacities=None, scale=1.0,
        ),
    )
    return wire_bytes([msg])


class MessageSizes:
    """Exact per-message accounting: wraps viser's per-client ``queue_message`` and encodes each
    message alone (one frame per message; real frames batch several and compress a little better)."""

    def __init__(self) -> None:
        from collections import Counter

        from viser.infra import _infra

        self.sizes: Counter = Counter()
        self.on = False
        cls: Any = _infra.WebsockClientConnection  # Any: its queue_message is wrapped below
        orig = cls.queue_message
        me = self

        def queue_message(conn, message):
            if me.on:
                try:
                    me.sizes[type(message).__name__] += wire_bytes([message])
                except Exception:
                    pass
            return orig(conn, message)

        cls.queue_message = queue_message


SIZES = MessageSizes()


def start(spec: str, ws: Path, **kw):
    app = StudioApp(spec, port=0, workspace=ws, verbose=False, session_lookup_timeout_s=1.0, **kw)
    c = FakeClient(app.port)
    t0 = time.perf_counter()
    while not app.sessions:
        time.sleep(0.01)
    s = next(iter(app.sessions.values()))
    while "ready" not in s.extras:
        time.sleep(0.01)
    ready = time.perf_counter() - t0
    assert s.worker is not None  # a connected tab has its planning worker
    s.worker.wait_idle(300)
    c.wait_quiet(1.0)
    return app, c, s, ready


def split_bytes(c: FakeClient, mark: int = 0) -> tuple[int, int]:
    scene, gui = 0.0, 0.0
    with c.lock:
        frames = list(c.frames[mark:])
    for _, b, types in frames:
        g = sum(1 for t in types if t.startswith("Gui") or t in ("RegisterCommandMessage", "ThemeConfigurationMessage"))
        gui += b * g / max(1, len(types))
        scene += b * (len(types) - g) / max(1, len(types))
    return int(scene), int(gui)


def free_cells(s, n, seed=0):
    rng = np.random.default_rng(seed)
    ys, xs = np.nonzero(~s.grid.occupancy)
    idx = rng.choice(len(xs), size=n, replace=False)
    return [(int(xs[i]), int(ys[i])) for i in idx if (int(xs[i]), int(ys[i])) not in (s.start, s.goal)]


def toggle_bytes(c, s, cells):
    out = []
    for cell in cells:
        m = c.mark()
        c.click_cell(s.grid, cell)
        t0 = time.perf_counter()
        while s.grid.occupancy[cell[1], cell[0]] == False and time.perf_counter() - t0 < 5:  # noqa: E712
            time.sleep(0.002)
        c.wait_quiet(0.25, since=m)
        out.append(c.bytes_since(m))
        c.click_cell(s.grid, cell)  # toggle back, keep the map as it was
        c.wait_quiet(0.25, since=c.mark())
    return out


def checkerboard_chunk_bytes(ws: Path) -> int:
    from spraypath.core.grid import GridMap
    from spraypath.core.io import save_map

    occ = np.zeros((200, 200), bool)
    occ[:32, :32] = (np.add.outer(np.arange(32), np.arange(32)) % 2) == 0
    occ[0, 0] = False
    p = ws / "checker.npz"
    save_map(GridMap(occ, resolution=0.1, name="checker", meta={"start": (100, 100), "goal": (150, 150)}), p)
    app, c, s, _ = start(str(p), ws / "w", plan_on_connect=False)
    try:
        s.auto_replan = False
        return max(toggle_bytes(c, s, [(1, 1), (0, 1)]))
    finally:
        c.close()
        app.stop()


def replan_times(spec: str, ws: Path, planner: str, n: int = 20, *, peer: bool = False) -> dict[str, list[float]]:
    """Toggle -> new plan, ``n`` clicks at free cells (each clicked twice: on, then off again).
    ``child``: the studio as shipped (every plan in a planning child); with ``peer``, every other
    click plans on a thread in the studio's process instead (``run_plan``, as before 3e3de44),
    interleaved so both see the same edits and the same load: ``thread``. ``texture``: click ->
    the plan's footprint texture drawn (it follows the plan, off its path); ``run_plan``: the
    thread runs' own planning time."""
    app, c, s, _ = start(spec, ws)
    try:
        s.planner = planner
        s.request_plan()
        s.worker.wait_idle(60)
        out: dict[str, list[float]] = {"child": [], "thread": [], "texture": [], "run_plan": []}
        got: dict[str, float] = {}
        s.on("plan", lambda outcome: got.__setitem__("t", time.perf_counter()) if outcome.grid is s.grid else None)
        child_cells = s.worker.process_threshold_cells
        k = 0
        for cell in free_cells(s, n + 5, seed=7)[:n]:
            for _ in range(2):
                mode = "thread" if peer and k % 2 else "child"
                k += 1
                s.worker.process_threshold_cells = 1 << 62 if mode == "thread" else child_cells
                got.clear()
                t0 = time.perf_counter()
                c.click_cell(s.grid, cell)
                while "t" not in got and time.perf_counter() - t0 < 10:
                    time.sleep(0.001)
                out[mode].append(got.get("t", float("nan")) - t0)
                s.layer.wait_footprint(30)
                if mode == "child":
                    out["texture"].append(time.perf_counter() - t0)
                else:
                    out["run_plan"].append(s.plan.elapsed_s if s.plan is not None else float("nan"))
                s.worker.wait_idle(30)
                c.wait_quiet(0.2)
        s.worker.process_threshold_cells = child_cells
        return out
    finally:
        c.close()
        app.stop()


def _ms(v: list[float]) -> tuple[float, float, float]:
    t = sorted(1e3 * x for x in v)
    return statistics.median(t), t[int(0.9 * (len(t) - 1))], t[-1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 2000 x 2000 map")
    ap.add_argument("--toggles", type=int, default=20)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-studio-"))

    print("## initial scene and one toggle (200 x 200, random, seed 1)")
    print("| map | received [KiB] | of which scene | GUI | obstacles (chunks) [KiB] | naive obstacles [KiB] | ratio | toggle median [KiB] | toggle max [KiB] | naive toggle [KiB] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for spec in ("random:200:0.1:1", "random:200:0.2:1", "tunnel:7"):
        SIZES.sizes.clear()
        SIZES.on = True
        app, c, s, ready = start(spec, tmp / spec.replace(":", "_"))
        SIZES.on = False
        try:
            scene, gui = split_bytes(c)
            obst = SIZES.sizes["BatchedMeshesMessage"]
            naive = naive_obstacle_bytes(s.grid)
            s.auto_replan = False
            tb = toggle_bytes(c, s, free_cells(s, args.toggles))
            print(f"| {spec} ({s.grid.width} x {s.grid.height}, {s.grid.obstacle_fraction:.0%}) | {(scene + gui) / 1024:.0f} | {scene / 1024:.0f} | "
                  f"{gui / 1024:.0f} | {obst / 1024:.0f} ({len(s.layer.chunk_keys)}) | {naive / 1024:.0f} | {naive / max(obst, 1):.1f}x | "
                  f"{statistics.median(tb) / 1024:.1f} | {max(tb) / 1024:.1f} | {naive / 1024:.0f} |")
            others = sorted(((k, v) for k, v in SIZES.sizes.items() if v > 4096), key=lambda kv: -kv[1])
            print("  largest message types [KiB]: " + ", ".join(f"{k} {v / 1024:.0f}" for k, v in others[:6]))
        finally:
            c.close()
            app.stop()
    print(f"worst-case chunk (32 x 32 checkerboard, 511 unmergeable cells): one toggle = {checkerboard_chunk_bytes(tmp) / 1024:.1f} KiB (limit 32 KiB)")

    print("\n## toggle -> new plan of the edited map (200 x 200, 10%, seed 1), re-plan on edit")
    print(f"load average before: {os.getloadavg()[0]:.1f}; {2 * args.toggles} clicks per planner, every other one planned on a thread (the peer)")
    print("| planner | child: median [ms] | p90 [ms] | max [ms] | texture drawn, median [ms] | peer: plan on a thread, median [ms] | its `run_plan` [ms] | target |")
    print("|---|---|---|---|---|---|---|---|")
    for planner in ("adaptive", "traditional", "pipeline"):
        t = replan_times("random:200:0.1:1", tmp / f"rp-{planner}", planner, args.toggles, peer=True)
        med, p90, mx = _ms(t["child"])
        print(f"| {planner} | {med:.1f} | {p90:.1f} | {mx:.1f} | {_ms(t['texture'])[0]:.1f} | {_ms(t['thread'])[0]:.1f} | "
              f"{_ms(t['run_plan'])[0]:.1f} | < 150 ms |")
    print(f"load average after: {os.getloadavg()[0]:.1f}")

    if not args.quick:
        print("\n## 2000 x 2000 (random:2000:0.1:1)")
        t0 = time.perf_counter()
        app, c, s, ready = start("random:2000:0.1:1", tmp / "big")
        try:
            scene, gui = split_bytes(c)
            p = s.plan
            print(f"load map + start server {app_start_s:.2f} s" if (app_start_s := 0) else "", end="")
            print(f"tab ready (GUI + scene built) {ready:.2f} s; first plan ({s.planner}) {p.elapsed_s:.2f} s, "
                  f"{'found' if p.success else 'failed: ' + p.reason}; sent {scene / 2**20:.1f} MiB scene + {gui / 1024:.0f} KiB GUI "
                  f"in {len(s.layer.chunk_keys)} block and {len(s.layer.flat_chunk_keys)} flat chunks of {s.layer.chunk_size} cells; naive obstacles {naive_obstacle_bytes(s.grid) / 2**20:.1f} MiB; "
                  f"total {time.perf_counter() - t0:.1f} s")
            s.auto_replan = False
            tb = toggle_bytes(c, s, free_cells(s, 5))
            print(f"one toggle on 2000 x 2000: median {statistics.median(tb) / 1024:.1f} KiB")
        finally:
            c.close()
            app.stop()


if __name__ == "__main__":
    main()
