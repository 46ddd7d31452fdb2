"""Scan tab: a 3-D tunnel scan drawn in the scene, coloured by spray quality or shotcrete thickness.

When the tab's map came from a scan (``spraypath studio SCAN``, the Map tab's bundled
``roadway_scan.ply``, or an uploaded ``.ply``/``.obj``/``.stl``/``.glb``/``.xyz``:
:mod:`studio.scanfiles`), the scan itself is drawn (:mod:`studio.scene.scan`) and the tab offers:

* **Show**: the scan, or the grid it was sliced into (the grid's walls, roof and unknown layer come
  back; the scan is hidden);
* **Colour by**: *shotcrete thickness* (over-break fill + layer over each face, to the roadway's
  median cross-section, with under-break to scale first) or *coverage quality* (what the planned
  path lets the nozzle spray of the real surface: good, fair, uncovered; the floor is not sprayed);
* the legend (areas of the whole scan), the figures (fill, layer, under-break, coverage, stations,
  time, material; :func:`core.api.spray_scan`) and the report as JSON / the stations as CSV.

The thickness shows first (it needs no path); the coverage follows each successful plan of the tab
(the Plan tab; re-planned after edits) or *Compute coverage* (the fused pipeline's own path when
there is no plan). Everything is computed by the core on the whole scan, off the event loop; the
tab holds the results and draws. State: ``session.extras["scan"]`` (the :class:`ScanPanel`).
"""

from __future__ import annotations

import html
import threading
import time
import traceback
from typing import TYPE_CHECKING, Any

import numpy as np
from viser import Icon

from ..anim.player import BackgroundTask
from ..anim.player import md_escape as _md
from ..mapfiles import safe_stem
from ..scanfiles import ScanDoc, register, scan_of
from ..scene.scan import MODES, PLAIN_RGB, Classes, ScanLayer, legend_html, quality_classes, thickness_classes
from . import scene_of

if TYPE_CHECKING:
    from spraypath.core.scan import ScanSpray

    from ..plan_service import PlanOutcome
    from ..session import MapState, Session

TAB = "Scan"
ORDER = 10

SHOW = {"scan": "The scan (3-D surface)", "grid": "The grid (sliced from the scan)"}
_GRID_LAYERS = ("walls", "roof", "unknown")
"""View settings the scan view turns off (and the grid view restores)."""
_GRID_DEFAULTS: dict[str, Any] = {"walls": True, "roof": None, "unknown": True}
"""What the grid view restores when the settings it would restore are the scan view's own."""
NO_SCAN = ("_No scan open._ Open one: **Map > New map > Preset** `roadway_scan.ply`, **Map > Open / save > "
           "Upload map** with a `.ply`, `.obj`, `.stl`, `.glb` or `.xyz`, or start `spraypath studio SCAN`.")


class ScanPanel:
    """The Scan tab of one browser tab."""

    def __init__(self, session: Session) -> None:
        self.session = session
        gui = session.gui
        assert gui is not None, "panels are built for a live tab (session.gui set)"
        self.gui = gui
        self.layer = ScanLayer(scene_of(session))
        self.lock = threading.RLock()
        self.doc: ScanDoc | None = None
        self.classes: dict[str, Classes] = {}
        self.spray: ScanSpray | None = None
        self.task: BackgroundTask | None = None
        self.cov_task: BackgroundTask | None = None
        self._saved_view: dict[str, Any] | None = None
        self.thickness_error = ""
        """Why the scan has no thickness figures ("" when it has them)."""
        self._followed: tuple[ScanDoc | None, bool] | None = None
        """What :meth:`follow` last saw: the scan, and whether the map is a scan's grid without it."""
        self._closed = False
        self._build()
        app = session.app
        initial = getattr(app, "initial_scan", None) if app is not None else None
        if isinstance(initial, ScanDoc):
            register(session, initial)
        session.on("state", self._on_state)
        session.on("plan", self._on_plan)
        session.extras.setdefault("cleanup", []).append(self.close)
        self.follow()

    # ------------------------------------------------------------------ GUI
    def _build(self) -> None:
        gui = self.gui
        self.status = gui.add_markdown(NO_SCAN)
        self.show_dd = gui.add_dropdown("Show", tuple(SHOW.values()), initial_value=SHOW["scan"], disabled=True,
                                        hint="The scanned surface, or the occupancy grid sliced from it over the robot's height band.")
        self.mode_dd = gui.add_dropdown("Colour by", (MODES["thickness"], MODES["quality"]), initial_value=MODES["thickness"],
                                        disabled=True, hint="Shotcrete depth per face (over-break fill + layer), or the spray "
                                        "quality the planned path gives each face.")
        self.legend = gui.add_html("")
        self.cover = gui.add_button("Compute coverage", icon=Icon.SPRAY, disabled=True,
                                    hint="Spray the real surface from the planned path (the fused pipeline's own path if there is no plan).")
        self.auto = gui.add_checkbox("Re-run the coverage when the plan changes", True)
        self.progress = gui.add_progress_bar(0.0, animated=True, visible=False, color="orange")
        self.metrics = gui.add_html("")
        with gui.add_folder("Export", expand_by_default=False):
            self.json_b = gui.add_button("Scan spray report (JSON)", icon=Icon.DOWNLOAD)
            self.csv_b = gui.add_button("Scan stations (CSV)", icon=Icon.DOWNLOAD)

        @self.show_dd.on_update
        def _(_e: object) -> None:
            self.set_show(self._key(SHOW, self.show_dd.value, "scan"))

        @self.mode_dd.on_update
        def _(_e: object) -> None:
            self.set_mode(self._key(MODES, self.mode_dd.value, "thickness"))

        @self.cover.on_click
        def _(_e: object) -> None:
            self.compute_coverage(use_plan=True, quiet=False)

        self.json_b.on_click(lambda _e: self.export("json"))
        self.csv_b.on_click(lambda _e: self.export("csv"))

    @staticmethod
    def _key(table: dict[str, str], label: Any, default: str) -> str:
        return next((k for k, v in table.items() if v == label), default)

    # ------------------------------------------------------------------ following the map
    def follow(self) -> None:
        """Open the scan the tab's map came from (or close the one shown if there is none)."""
        doc = scan_of(self.session)
        gone = doc is None and "scan" in self.session.grid.meta
        with self.lock:
            if (doc, gone) == self._followed:
                return
            self._followed = (doc, gone)
            self._reset()
            self.doc = doc
        if doc is None:
            self.status.content = (("_This map was sliced from a 3-D scan that this tab no longer holds (a scan is not "
                                    "saved in the workspace, only its grid)._ ") if gone else "") + NO_SCAN
            self.set_show("grid", quiet=True)
            for h in (self.show_dd, self.mode_dd, self.cover):
                h.disabled = True
            return
        self.status.content = f"… Drawing the scan {_md(doc.label)}"
        self.progress.visible = True
        self.task = BackgroundTask(lambda t: self._prepare(doc), name=f"scan-draw-{self.session.id}",
                                   on_done=lambda _r: self._drawn(doc), on_error=self._error)

    def _reset(self) -> None:
        for t in (self.task, self.cov_task):
            if t is not None:
                t.cancel()
        self.task = self.cov_task = None
        self.layer.clear()
        self.classes.clear()
        self.spray = None
        self.legend.content = self.metrics.content = ""

    def _prepare(self, doc: ScanDoc) -> None:
        """Off the event loop: the drawing mesh and the thickness (shared by the tabs of one scan), drawn."""
        from spraypath.core.scan.display import class_per_drawn, shotcrete_depth_m

        mesh = doc.draw_mesh()
        surf = doc.prepared.surface
        try:
            _design, th = doc.thickness()
        except ValueError as exc:  # no design to measure to (e.g. too coarse a scan): the scan drawn plain
            self.thickness_error = str(exc)
            cl = Classes(np.zeros(surf.n_faces, np.int64), ("scan surface (no thickness)",), (PLAIN_RGB,))
        else:
            self.thickness_error = ""
            cl = thickness_classes(shotcrete_depth_m(th), sprayed=th.sprayed, underbreak=th.underbreak,
                                   layer_m=th.params.layer_thickness_m)
        drawn = class_per_drawn(cl.per_face, surf.areas, mesh.owner, mesh.n_faces, n_classes=len(cl.labels))
        with self.lock:
            if self.doc is not doc or self._closed:
                return
            self.classes["thickness"] = cl
            self.layer.draw("thickness", mesh, drawn, cl)

    def _drawn(self, doc: ScanDoc) -> None:
        if self.doc is not doc or self._closed:
            return
        self.progress.visible = False
        for h in (self.show_dd, self.mode_dd, self.cover):
            h.disabled = False
        self.set_show("scan", quiet=True)
        self.set_mode("thickness")
        mesh = doc.draw_mesh()
        s = doc.prepared.scan
        self.status.content = (f"✔ **{_md(doc.label)}**: {_md(s.describe())}; drawn as {mesh.n_faces:,} of "
                               f"{doc.prepared.surface.n_faces:,} triangles" + (f" (clustered at {mesh.cell_m * 100:.0f} cm)" if mesh.cell_m else ""))
        self._metrics()
        plan = self.session.plan
        if plan is not None and getattr(plan, "success", False) and plan.grid is self.session.grid and self.auto.value:
            self.compute_coverage(use_plan=True, quiet=True)

    def _error(self, exc: BaseException) -> None:
        if self._closed:
            return
        self.progress.visible = False
        self.status.content = f"✖ {_md(str(exc))}"
        if not isinstance(exc, ValueError):
            traceback.print_exception(exc)
        self.session.notify("Scan not drawn", str(exc), "warning" if isinstance(exc, ValueError) else "error")

    # ------------------------------------------------------------------ switches
    def set_show(self, what: str, *, quiet: bool = False) -> None:
        """``"scan"``: draw the scan, hide the grid's walls, roof and unknown layer; ``"grid"``: back."""
        if what not in SHOW:
            raise ValueError(f"show must be one of {', '.join(SHOW)}, got {what!r}")
        s = self.session
        on = what == "scan" and self.doc is not None
        if self._closed:
            return
        with self.lock:
            self.layer.set_visible(on)
            if on and self._saved_view is None:
                self._saved_view = {k: getattr(s.view, k) for k in _GRID_LAYERS}
                for k in _GRID_LAYERS:
                    s.set_view(k, False)
            elif not on and self._saved_view is not None:
                saved, self._saved_view = self._saved_view, None
                if not saved["walls"] and not saved["unknown"]:  # saved in the scan view (a restored workspace)
                    saved = dict(_GRID_DEFAULTS)
                for k, v in saved.items():
                    s.set_view(k, v)
            elif not on and "scan" in s.grid.meta and not s.view.walls and not s.view.unknown:
                for k, v in _GRID_DEFAULTS.items():  # a scan's grid restored in the scan view, its scan not held
                    s.set_view(k, v)
        label = SHOW["scan" if on else "grid"]
        if self.show_dd.value != label:
            self.show_dd.value = label  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only

    def set_mode(self, mode: str) -> None:
        """Colour the scan by ``mode`` (:data:`studio.scene.scan.MODES`)."""
        if mode not in MODES:
            raise ValueError(f"colour mode must be one of {', '.join(MODES)}, got {mode!r}")
        with self.lock:
            self.layer.show(mode)
            cl = self.classes.get(mode)
        if self.mode_dd.value != MODES[mode]:
            self.mode_dd.value = MODES[mode]  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        self._legend(mode, cl)

    def _legend(self, mode: str, cl: Classes | None) -> None:
        doc = self.doc
        if doc is None:
            self.legend.content = ""
            return
        if cl is None:
            wait = ("_Coverage not computed yet: plan a path (Plan tab) or press **Compute coverage**._"
                    if mode == "quality" else "_Computing..._")
            self.legend.content = f"<div style='font-size:0.85em;opacity:.8'>{html.escape(MODES[mode])}: {wait}</div>"
            return
        from spraypath.core.scan.display import class_areas

        areas = class_areas(cl.per_face, doc.prepared.surface.areas, n_classes=len(cl.labels))
        note = ("shotcrete from the rock to the lining, normal to the design: over-break + the layer; design: the "
                "roadway's median cross-section"
                if mode == "thickness" else "best pose per face along the route; the floor is not sprayed")
        if mode == "thickness" and self.thickness_error:
            note = f"no thickness figures: {self.thickness_error}"
        self.legend.content = legend_html(MODES[mode], cl, areas, note)

    # ------------------------------------------------------------------ coverage
    def _plan_path(self) -> np.ndarray | None:
        out = self.session.plan
        if out is None or not getattr(out, "success", False) or out.grid is not self.session.grid:
            return None
        return np.asarray(out.path_m, dtype=np.float64).reshape(-1, 2)

    def compute_coverage(self, *, use_plan: bool = True, quiet: bool = False) -> BackgroundTask | None:
        """Spray the scan's surface (:func:`core.api.spray_scan`) off the event loop, from the tab's
        plan (else the fused pipeline's own path on the scan's grid)."""
        doc = self.doc
        if doc is None:
            if not quiet:
                self.session.notify("No scan", "Open a scan first (Map tab).", "warning")
            return None
        path = self._plan_path() if use_plan else None
        if self.cov_task is not None:
            self.cov_task.cancel()

        robot, safety = self.session.robot, self.session.safety

        def job(_t: BackgroundTask) -> ScanSpray:
            from spraypath.core.api import spray_scan

            design = doc.thickness()[0] if not self.thickness_error else None
            # the front door, for the tab's robot (the plan's route, else the pipeline's on the scan's grid)
            return spray_scan(doc.prepared, path_m=path, design=design, robot=robot, safety=safety).result

        self.progress.visible = True
        self.status.content = f"… Spraying the scanned surface of {_md(doc.label)}"
        self.cov_task = BackgroundTask(job, name=f"scan-cover-{self.session.id}", start=False,
                                       on_done=lambda r: self._covered(doc, r), on_error=self._error)
        self.cov_task.start()
        return self.cov_task

    def _covered(self, doc: ScanDoc, sp: ScanSpray) -> None:
        from spraypath.core.scan.display import class_per_drawn, face_quality

        if self.doc is not doc or self._closed:
            return
        mesh = doc.draw_mesh()
        surf = doc.prepared.surface
        cov = sp.coverage
        cl = quality_classes(face_quality(surf, cov.targets, cov.quality))
        drawn = class_per_drawn(cl.per_face, surf.areas, mesh.owner, mesh.n_faces, n_classes=len(cl.labels))
        with self.lock:
            if self.doc is not doc:
                return
            self.spray = sp
            self.classes["quality"] = cl
            self.layer.draw("quality", mesh, drawn, cl)
            self.layer.show(self.layer.mode)
        self.progress.visible = False
        self.status.content = (f"✔ **{_md(doc.label)}**: coverage {cov.area_coverage:.1%} of the sprayed area along "
                               f"{cov.path_length_m:.1f} m, {cov.rays:,} rays ({_md(cov.engine)}) in {cov.time_s:.1f} s")
        self._legend(self.layer.mode, self.classes.get(self.layer.mode))
        self._metrics()

    def _metrics(self) -> None:
        doc = self.doc
        if doc is None:
            self.metrics.content = ""
            return
        if self.thickness_error:
            self.metrics.content = f"<div style='font-size:0.85em'>No thickness: {html.escape(self.thickness_error)}</div>"
            return
        _design, th = doc.thickness()
        summ = th.summary(doc.prepared.surface.areas)
        rows = [("Shotcrete", f"{summ['total_m3']:.2f} m³", f"fill {summ['fill_m3']:.2f} + layer {summ['layer_m3']:.2f}"),
                ("Under-break", f"{summ['underbreak_m2']:.2f} m²", f"{len(summ['scale'])} patches to scale, "
                 f"max {summ['max_underbreak_depth_m'] * 100:.0f} cm"),
                ("Design", f"{summ['design']['area_m2']:.2f} m²", "the roadway's median cross-section")]
        sp = self.spray
        if sp is not None:
            d = sp.to_dict()
            rows += [("Coverage", f"{d['area_coverage']:.1%}", f"{d['covered_area_m2']:.0f} of {d['area_m2']:.0f} m²"),
                     ("Good quality", f"{d['good_area_fraction']:.1%}", "of the covered area"),
                     ("Stations", f"{len(d['stations'])}", f"lower bound {d['station_lower_bound']}"),
                     ("Time", f"{d['time_s'] / 60:.1f} min", f"spray {d['spray_s'] / 60:.1f} min"),
                     ("Material", f"{d['material_m3']:.2f} m³", "fill + layer, with rebound")]
        body = "".join(f"<tr><td style='opacity:.75;padding-right:6px'>{html.escape(a)}</td><td><b>{html.escape(b)}</b></td>"
                       f"<td style='opacity:.65;padding-left:6px'>{html.escape(c)}</td></tr>" for a, b, c in rows)
        self.metrics.content = f"<div style='font-size:0.85em'><table>{body}</table></div>"

    # ------------------------------------------------------------------ session events
    def _on_state(self, old: MapState, new: MapState, label: str) -> None:
        if self._closed:
            return
        self.follow()

    def _on_plan(self, outcome: PlanOutcome | None) -> None:
        if self._closed or self.doc is None or not self.auto.value:
            return
        if outcome is not None and getattr(outcome, "success", False) and self.classes.get("thickness") is not None:
            self.compute_coverage(use_plan=True, quiet=True)

    # ------------------------------------------------------------------ export
    def export_file(self, kind: str) -> tuple[str, bytes]:
        """``(file name, bytes)``: the scan's spray report (JSON) or its stations (CSV)."""
        sp, doc = self.spray, self.doc
        if sp is None or doc is None:
            raise ValueError("no coverage computed yet: plan a path or press Compute coverage")
        stem = f"{safe_stem(doc.label, 'scan')}-scan-spray"
        if kind == "json":
            from spraypath.core.export import document_to_json

            return f"{stem}.json", document_to_json(sp.to_dict()).encode("utf-8")
        if kind == "csv":
            return f"{stem}-stations.csv", sp.stations_csv().encode("utf-8")
        raise ValueError(f"unknown export {kind!r}")

    def export(self, kind: str) -> None:
        try:
            name, data = self.export_file(kind)
        except ValueError as exc:
            self.session.notify("Nothing exported", str(exc), "warning")
            return
        if self.session.client is not None:
            self.session.client.send_file_download(name, data, save_immediately=True)

    def wait_idle(self, timeout_s: float = 60.0) -> bool:
        """Wait until no drawing or coverage task runs (tests); False on timeout."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if not any(t is not None and t.running for t in (self.task, self.cov_task)):
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        self._closed = True
        for t in (self.task, self.cov_task):
            if t is not None:
                t.cancel()


def build(session: Session) -> ScanPanel:
    panel = ScanPanel(session)
    session.extras["scan"] = panel
    return panel


__all__ = ["ScanPanel", "SHOW", "build"]
