"""Compare tab: two or more planners or pipeline ablations on the same map, their paths drawn
together in distinct colours (the table header is the legend) and their metrics side by side, the
best per row in bold green and each column's difference to the first (:mod:`studio.compare`).

The runs go through core off the event loop (:class:`studio.animation.BackgroundTask`, progress
bar, Cancel). Paths are drawn under ``/sp/ext/compare``; state lives in
``session.extras["compare"]`` (the :class:`ComparePanel`).
"""

from __future__ import annotations

import html
import threading
import time
import traceback
from typing import Any

import numpy as np

from ..animation import BackgroundTask
from ..animation import md_escape as _md
from ..anim_draw import SceneHider, layer_z, polyline_segments
from ..compare import CHOICES, DEFAULT_KEYS, DESCRIPTIONS, PALETTE, Comparison, comparison_table, run_comparison, table_html

TAB = "Compare"
ORDER = 10

ROOT = "/sp/ext/compare"
_HIDE = ["/sp/plan/raw", "/sp/plan/raw_nodes", "/sp/plan/repaired", "/sp/plan/smoothed", "/sp/plan/unsafe_nodes",
         "/sp/plan/unsafe_segments"]


class ComparePanel:
    """The Compare tab of one browser tab (one session)."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self.gui = session.gui
        self.scene = session.layer.scene if session.layer is not None else session.client.scene
        self.lock = threading.RLock()
        self.task: BackgroundTask | None = None
        self.comparison: Comparison | None = None
        self.nodes: list[Any] = []
        self.hider = SceneHider(self.scene)
        self._closed = False
        self._build()
        session.on("plan", self._on_plan)
        session.extras.setdefault("cleanup", []).append(self.close)

    def _build(self) -> None:
        gui = self.gui
        h: dict[str, Any] = {}
        self.h = h
        gui.add_markdown("Run several planners or pipeline ablations **on the same map** and see their paths together "
                         "and their metrics side by side.")
        h["actions"] = gui.add_button_group("", ("Compare", "Cancel", "Clear"))
        h["progress"] = gui.add_progress_bar(0.0, animated=True, visible=False, color="orange")
        h["status"] = gui.add_markdown("_Tick two or more entries below and press **Compare**._")
        h["table"] = gui.add_html("")
        with gui.add_folder("Planners and ablations", expand_by_default=True):
            h["keys"] = {k: gui.add_checkbox(label, k in DEFAULT_KEYS, hint=DESCRIPTIONS.get(k)) for k, label in CHOICES.items()}
        with gui.add_folder("Options", expand_by_default=False):
            h["track"] = gui.add_checkbox("Track each path with the DWA", False,
                                          hint="Drive every path through one Sec 4.4 world (a moving and an unknown obstacle); slower.")
            h["seed"] = gui.add_number("Scenario seed", 0, min=0, max=2**31 - 1, step=1,
                                       hint="Places the Sec 4.4 obstacles relative to the first column's path.")
            h["hide_plan"] = gui.add_checkbox("Hide the current plan while comparing", True)

        @h["actions"].on_click
        def _(e: Any) -> None:
            v = e.target.value
            if v == "Compare":
                self.start()
            elif v == "Cancel":
                self.cancel()
            elif v == "Clear":
                self.clear()

    def selected(self) -> list[str]:
        return [k for k, cb in self.h["keys"].items() if cb.value]

    # ------------------------------------------------------------------ run
    def start(self, keys: list[str] | None = None, *, track: bool | None = None) -> BackgroundTask | None:
        s = self.session
        keys = list(keys) if keys is not None else self.selected()
        if len(keys) < 2:
            s.notify("Choose two or more", "Tick at least two planners or modes to compare.", "warning")
            return None
        with s.lock:
            st = s.state
            if st.start is None or st.goal is None:
                s.notify("Nothing to compare", "Place a start and a goal first.", "warning")
                return None
            grid, start, goal = st.grid, st.start, st.goal
            params = dict(s.params)
        do_track = bool(self.h["track"].value) if track is None else bool(track)
        seed = int(self.h["seed"].value)
        if self.task is not None:
            self.task.cancel()

        def job(task: BackgroundTask) -> Comparison:
            return run_comparison(grid, start, goal, keys, planner_params=params, track=do_track, seed=seed,
                                  progress=task.progress, check=task.check)

        h = self.h
        h["progress"].value = 0.0
        h["progress"].visible = True
        h["status"].content = f"… Comparing {len(keys)} entries"
        task = BackgroundTask(job, name=f"compare-{s.id}", on_progress=self._on_progress, on_done=self._on_done,
                              on_error=self._on_error, start=False)
        self.task = task
        task.start()
        self._elapsed(task)
        return task

    def _elapsed(self, task: BackgroundTask) -> None:
        def loop() -> None:
            while task.running and not self._closed:
                time.sleep(0.5)
                if task.running and self.task is task:
                    self.h["status"].content = f"… {_md(task.last.message or 'Comparing')} ({task.elapsed_s:.1f} s)"
        threading.Thread(target=loop, daemon=True, name="compare-elapsed").start()

    def _on_progress(self, fraction: float | None, message: str) -> None:
        self.h["progress"].value = 100.0 * (fraction if fraction is not None else 0.5)
        self.h["status"].content = f"… {_md(message)}"

    def _on_error(self, exc: BaseException) -> None:
        self.h["progress"].visible = False
        self.h["status"].content = f"✖ {_md(str(exc))}"
        self.session.notify("Comparison failed", str(exc), "warning" if isinstance(exc, ValueError) else "error")

    def _on_done(self, cmp: Comparison) -> None:
        self.h["progress"].visible = False
        try:
            self.show(cmp)
        except Exception as exc:
            traceback.print_exc()
            self._on_error(exc)

    def cancel(self) -> bool:
        t = self.task
        if t is None or not t.cancel():
            self.session.notify("Nothing to cancel", "No comparison is running.", "info")
            return False
        self.h["progress"].visible = False
        self.h["status"].content = "■ Cancelled"
        return True

    # ------------------------------------------------------------------ drawing
    def show(self, cmp: Comparison) -> None:
        """Draw every entry's path in its colour and fill the table."""
        with self.lock:
            self._drop_nodes()
            g = cmp.grid
            sc = self.scene
            n = len(cmp.entries)
            for i, e in enumerate(cmp.entries):
                col = PALETTE[i % len(PALETTE)]
                if not e.success or len(e.path_m) < 2:
                    continue
                # first entry thickest and lowest: where paths overlap, every colour stays visible as a stripe
                self.nodes.append(sc.add_line_segments(
                    f"{ROOT}/path{i}", polyline_segments(e.path_m, layer_z(g, 1.5 + 0.25 * i)), col, thickness=3.0 + 2.5 * (n - 1 - i),
                    thickness_units="screen"))
                if e.tracking is not None:
                    tr = np.asarray(e.tracking.trajectory)[:, 1:3]
                    self.nodes.append(sc.add_line_segments(
                        f"{ROOT}/driven{i}", polyline_segments(tr, layer_z(g, 3.0 + 0.25 * i)), tuple(int(0.55 * c) for c in col),
                        thickness=1.5, thickness_units="screen"))
            if self.h["hide_plan"].value:
                self.hider.hide(_HIDE)
            self.comparison = cmp  # published once its paths are drawn (readers poll it)
            rows = comparison_table(cmp)
            self.h["table"].content = table_html(cmp, rows)
            ok = sum(e.success for e in cmp.entries)
            self.h["status"].content = (f"✔ {len(cmp.entries)} entries on {_md(g.name or 'the map')} in "
                                        f"{cmp.elapsed_s:.2f} s ({ok} found a path)")

    def _drop_nodes(self) -> None:
        for h in self.nodes:
            try:
                h.remove()
            except Exception:
                pass
        self.nodes.clear()

    def clear(self) -> None:
        with self.lock:
            self._drop_nodes()
            self.comparison = None
            self.hider.restore()
        self.h["table"].content = ""
        self.h["status"].content = "_Cleared._"

    def _on_plan(self, outcome: Any) -> None:
        if self.comparison is not None and self.h["hide_plan"].value:
            self.hider.hide(_HIDE)

    @property
    def path_nodes(self) -> list[str]:
        """Names of the comparison's path nodes in the scene (tests)."""
        return [h.name for h in self.nodes if "/path" in h.name]

    def close(self) -> None:
        self._closed = True
        if self.task is not None:
            self.task.cancel()


def build(session: Any) -> ComparePanel:
    panel = ComparePanel(session)
    session.extras["compare"] = panel
    return panel
