"""Compare tab: two or more planners or pipeline ablations on the same map, their paths drawn
together in distinct colours (the table header is the legend) and their metrics side by side, the
best per row in bold green and each column's difference to the first (:mod:`studio.anim.compare_runs`).

The runs go through core off the event loop (:class:`studio.anim.player.BackgroundTask`, progress
bar, Cancel). Paths are drawn under ``/sp/ext/compare``; state lives in
``session.extras["compare"]`` (the :class:`ComparePanel`).

"Same seed, two disturbances" tracks one plan in one seeded Sec 4.4 world under two robustness
conditions (``core.experiments.robustness``) and draws both driven trajectories, the
pedestrians' tracks and a table of the run measures (:func:`studio.anim.runs.condition_pair`).
"""

from __future__ import annotations

import html
import threading
import time
import traceback
from typing import TYPE_CHECKING

import numpy as np
from viser import Icon

from ..anim.player import BackgroundTask
from ..anim.player import md_escape as _md
from ..anim.draw import SceneHider, layer_z
from ..anim.compare_runs import CHOICES, DEFAULT_KEYS, DESCRIPTIONS, PALETTE, Comparison, comparison_table, run_comparison, table_html
from ..anim.runs import CONDITION_LABELS, condition_key, condition_pair
from ..scene.meshing import polyline_segments
from . import scene_of

if TYPE_CHECKING:
    from viser import (GuiButtonGroupHandle, GuiButtonHandle, GuiCheckboxHandle, GuiDropdownHandle, GuiEvent, GuiHtmlHandle,
                       GuiMarkdownHandle, GuiNumberHandle, LineSegmentsHandle)
    from viser._gui_handles import GuiProgressBarHandle

    from spraypath.core.control.scenario import TrackingRun
    from spraypath.core.grid import GridMap

    from ..plan_service import PlanOutcome
    from ..session import Session

TAB = "Compare"
ORDER = 10

ROOT = "/sp/ext/compare"
_HIDE = ["/sp/plan/raw", "/sp/plan/raw_nodes", "/sp/plan/repaired", "/sp/plan/smoothed", "/sp/plan/unsafe_nodes",
         "/sp/plan/unsafe_segments"]


class CompareHandles:
    """The Compare tab's inputs (typed viser handles). Set once, by :meth:`ComparePanel._build`."""

    actions: GuiButtonGroupHandle
    progress: GuiProgressBarHandle
    status: GuiMarkdownHandle
    table: GuiHtmlHandle
    track: GuiCheckboxHandle
    seed: GuiNumberHandle
    hide_plan: GuiCheckboxHandle
    cond_a: GuiDropdownHandle
    cond_b: GuiDropdownHandle
    cond_latency: GuiCheckboxHandle
    cond_run: GuiButtonHandle
    cond_table: GuiHtmlHandle
    keys: dict[str, GuiCheckboxHandle]


class ComparePanel:
    """The Compare tab of one browser tab (one session)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        gui = session.gui
        assert gui is not None, "panels are built for a live tab (session.gui set)"
        self.gui = gui
        self.scene = scene_of(session)
        self.lock = threading.RLock()
        self.task: BackgroundTask | None = None
        self.comparison: Comparison | None = None
        self.conditions: tuple[tuple[str, TrackingRun], ...] | None = None
        """The last two-condition comparison: ``((condition, TrackingRun), ...)`` (tests read it)."""
        self.cond_task: BackgroundTask | None = None
        self.cond_nodes: list[LineSegmentsHandle] = []
        self.nodes: list[LineSegmentsHandle] = []
        self.hider = SceneHider(self.scene)
        self._closed = False
        self._build()
        session.on("plan", self._on_plan)
        session.extras.setdefault("cleanup", []).append(self.close)

    def _build(self) -> None:
        gui = self.gui
        h = CompareHandles()
        self.h = h
        gui.add_markdown("Run several planners or pipeline ablations **on the same map** and see their paths together "
                         "and their metrics side by side.")
        h.actions = gui.add_button_group("", ("Compare", "Cancel", "Clear"))
        h.progress = gui.add_progress_bar(0.0, animated=True, visible=False, color="orange")
        h.status = gui.add_markdown("_Tick two or more entries below and press **Compare**._")
        h.table = gui.add_html("")
        with gui.add_folder("Planners and ablations", expand_by_default=True):
            h.keys = {k: gui.add_checkbox(label, k in DEFAULT_KEYS, hint=DESCRIPTIONS.get(k)) for k, label in CHOICES.items()}
        with gui.add_folder("Options", expand_by_default=False):
            h.track = gui.add_checkbox("Track each path with the DWA", False,
                                          hint="Drive every path through one Sec 4.4 world (a moving and an unknown obstacle); slower.")
            h.seed = gui.add_number("Scenario seed", 0, min=0, max=2**31 - 1, step=1,
                                       hint="Places the Sec 4.4 obstacles relative to the first column's path.")
            h.hide_plan = gui.add_checkbox("Hide the current plan while comparing", True)
        with gui.add_folder("Same seed, two disturbances", expand_by_default=False):
            gui.add_markdown("<small>One plan and one seeded Sec 4.4 world (the seed above), tracked by the DWA under "
                             "two robustness conditions: see what pose noise, delay, slip, sensing noise or "
                             "pedestrians change.</small>")
            labels = tuple(CONDITION_LABELS.values())
            h.cond_a = gui.add_dropdown("Condition A", labels, initial_value=CONDITION_LABELS["nominal"])
            h.cond_b = gui.add_dropdown("Condition B", labels, initial_value=CONDITION_LABELS["combined"])
            h.cond_latency = gui.add_checkbox("DWA with every coping strategy", False)
            h.cond_run = gui.add_button("Track under both", icon=Icon.PLAYER_PLAY)
            h.cond_table = gui.add_html("")
        @h.cond_run.on_click
        def _(_e) -> None:
            self.start_conditions()

        @h.actions.on_click
        def _(e: GuiEvent[GuiButtonGroupHandle]) -> None:
            v = e.target.value
            if v == "Compare":
                self.start()
            elif v == "Cancel":
                self.cancel()
            elif v == "Clear":
                self.clear()

    def selected(self) -> list[str]:
        return [k for k, cb in self.h.keys.items() if cb.value]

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
        do_track = bool(self.h.track.value) if track is None else bool(track)
        seed = int(self.h.seed.value)
        if self.task is not None:
            self.task.cancel()

        def job(task: BackgroundTask) -> Comparison:
            return run_comparison(grid, start, goal, keys, planner_params=params, track=do_track, seed=seed,
                                  progress=task.progress, check=task.check)

        h = self.h
        h.progress.value = 0.0  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        h.progress.visible = True
        h.status.content = f"… Comparing {len(keys)} entries"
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
                    self.h.status.content = f"… {_md(task.last.message or 'Comparing')} ({task.elapsed_s:.1f} s)"
        threading.Thread(target=loop, daemon=True, name="compare-elapsed").start()

    def _on_progress(self, fraction: float | None, message: str) -> None:
        self.h.progress.value = 100.0 * (fraction if fraction is not None else 0.5)  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        self.h.status.content = f"… {_md(message)}"

    def _on_error(self, exc: BaseException) -> None:
        self.h.progress.visible = False
        self.h.status.content = f"✖ {_md(str(exc))}"
        self.session.notify("Comparison failed", str(exc), "warning" if isinstance(exc, ValueError) else "error")

    def _on_done(self, cmp: Comparison) -> None:
        self.h.progress.visible = False
        try:
            self.show(cmp)
        except Exception as exc:
            traceback.print_exc()
            self._on_error(exc)

    def cancel(self) -> bool:
        t = self.task
        ct = self.cond_task
        stopped_cond = ct is not None and ct.cancel()
        if (t is None or not t.cancel()) and not stopped_cond:
            self.session.notify("Nothing to cancel", "No comparison is running.", "info")
            return False
        self.h.progress.visible = False
        self.h.status.content = "■ Cancelled"
        return True

    # ------------------------------------------------------------------ two conditions
    def start_conditions(self, a: str | None = None, b: str | None = None) -> BackgroundTask | None:
        """Track the same seed under conditions ``a`` and ``b`` (default: the dropdowns') off the event loop."""
        s = self.session
        try:  # the dropdown values come from the tab: check them here
            ka = condition_key(a if a is not None else self.h.cond_a.value)
            kb = condition_key(b if b is not None else self.h.cond_b.value)
        except ValueError as exc:
            s.notify("Unknown disturbance", str(exc), "warning")
            return None
        with s.lock:
            st = s.state
            if st.start is None or st.goal is None:
                s.notify("Nothing to track", "Place a start and a goal first.", "warning")
                return None
            grid, start, goal = st.grid, st.start, st.goal
            robot, safety = s.robot, s.safety
        seed = int(self.h.seed.value)
        variant = "all" if bool(self.h.cond_latency.value) else "baseline"
        if self.cond_task is not None:
            self.cond_task.cancel()

        def job(task: BackgroundTask) -> tuple[GridMap, tuple[tuple[str, TrackingRun], ...]]:
            task.progress(0.1, f"Tracking under {ka} and {kb} (seed {seed})")
            runs = condition_pair(grid, start, goal, seed=seed, conditions=(ka, kb), variant=variant, check=task.check,
                                  robot=robot, safety=safety)
            return grid, tuple(zip((ka, kb), runs))

        self.h.progress.value = 0.0  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        self.h.progress.visible = True
        self.h.status.content = f"… Tracking seed {seed} under {_md(ka)} and {_md(kb)}"
        task = BackgroundTask(job, name=f"compare-cond-{s.id}", on_progress=self._on_progress,
                              on_done=self._on_conditions_done, on_error=self._on_error, start=False)
        self.cond_task = task
        task.start()
        self._elapsed(task)
        return task

    def _on_conditions_done(self, out: tuple[GridMap, tuple[tuple[str, TrackingRun], ...]]) -> None:
        self.h.progress.visible = False
        try:
            self.show_conditions(*out)
        except Exception as exc:
            traceback.print_exc()
            self._on_error(exc)

    def show_conditions(self, grid: GridMap, runs: tuple[tuple[str, TrackingRun], ...]) -> None:
        """Draw both driven trajectories (and the pedestrians' tracks) and fill the measures table."""
        from spraypath.core.control.tracking_metrics import measure_run

        with self.lock:
            for n in self.cond_nodes:
                try:
                    n.remove()
                except Exception:
                    pass
            self.cond_nodes.clear()
            rows: list[tuple[str, list[str]]] = [(k, []) for k in ("Reached the goal", "Collisions", "Min clearance [m]",
                                                                   "Time to goal [s]", "Mean path error [m]",
                                                                   "Turn reversals / m", "Oscillates", "Re-plans",
                                                                   "Stuck events", "Pedestrians")]
            for i, (_cond, tr) in enumerate(runs):
                col = PALETTE[i % len(PALETTE)]
                res = tr.result
                if res is None:
                    for _k, vals in rows:
                        vals.append("no plan")
                    continue
                self.cond_nodes.append(self.scene.add_line_segments(
                    f"{ROOT}/cond{i}", polyline_segments(np.asarray(res.trajectory)[:, 1:3], layer_z(grid, 3.5 + 0.25 * i)),
                    col, thickness=4.0 - 1.5 * i, thickness_units="screen"))
                mp = np.asarray(res.mover_positions)
                for j in range(mp.shape[1] if mp.ndim == 3 else 0):
                    self.cond_nodes.append(self.scene.add_line_segments(
                        f"{ROOT}/cond{i}_mover{j}", polyline_segments(mp[:, j], layer_z(grid, 3.2)),
                        _shade(col, 0.5, 100), thickness=1.0, thickness_units="screen"))
                m = res.metrics
                ms = measure_run(res)
                peds = sum(getattr(mv, "mode", "") == "wander" for mv in tr.scenario.world.movers) if tr.scenario else 0
                for (_k, vals), v in zip(rows, (
                        "yes" if m.success else f"no ({m.reason})", str(m.collisions),
                        f"{min(m.min_clearance_static_m, m.min_clearance_moving_m):.3f}",
                        f"{m.time_to_goal_s:.1f}" if m.success else "-", f"{ms.path_error_mean_m:.3f}",
                        f"{ms.oscillation:.3f}", "yes" if ms.oscillating else "no", str(m.replans),
                        str(m.stuck_events), str(peds))):
                    vals.append(v)
            self.conditions = runs
            head = "".join(
                f'<th style="color:rgb{PALETTE[i % len(PALETTE)]}">{html.escape(c)}</th>' for i, (c, _t) in enumerate(runs))
            body = "".join(f"<tr><td>{html.escape(k)}</td>" + "".join(f"<td>{html.escape(v)}</td>" for v in vals) + "</tr>"
                           for k, vals in rows)
            self.h.cond_table.content = (f'<table style="font-size:0.8em"><tr><th></th>{head}</tr>{body}</table>')
            self.h.status.content = f"✔ Tracked the same seed under {_md(runs[0][0])} and {_md(runs[-1][0])}"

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
                        f"{ROOT}/driven{i}", polyline_segments(tr, layer_z(g, 3.0 + 0.25 * i)), _shade(col, 0.55),
                        thickness=1.5, thickness_units="screen"))
            if self.h.hide_plan.value:
                self.hider.hide(_HIDE)
            self.comparison = cmp  # published once its paths are drawn (readers poll it)
            rows = comparison_table(cmp)
            self.h.table.content = table_html(cmp, rows)
            ok = sum(e.success for e in cmp.entries)
            self.h.status.content = (f"✔ {len(cmp.entries)} entries on {_md(g.name or 'the map')} in "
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
            for n in self.cond_nodes:
                try:
                    n.remove()
                except Exception:
                    pass
            self.cond_nodes.clear()
            self.conditions = None
            self.h.cond_table.content = ""
            self.comparison = None
            self.hider.restore()
        self.h.table.content = ""
        self.h.status.content = "_Cleared._"

    def _on_plan(self, outcome: PlanOutcome | None) -> None:
        if self.comparison is not None and self.h.hide_plan.value:
            self.hider.hide(_HIDE)

    @property
    def path_nodes(self) -> list[str]:
        """Names of the comparison's path nodes in the scene (tests)."""
        return [h.name for h in self.nodes if "/path" in h.name]

    def close(self) -> None:
        self._closed = True
        if self.task is not None:
            self.task.cancel()
        if self.cond_task is not None:
            self.cond_task.cancel()


def _shade(col: tuple[int, int, int], k: float, add: float = 0.0) -> tuple[int, int, int]:
    """``col`` with every channel ``int(k * c + add)`` (a darker or paler variant of a path colour)."""
    r, g, b = (int(k * c + add) for c in col)
    return r, g, b


def build(session: Session) -> ComparePanel:
    panel = ComparePanel(session)
    session.extras["compare"] = panel
    return panel
