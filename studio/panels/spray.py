"""Spray tab: what the planned path lets the robot spray (core.spray), drawn on the 3D walls.

* **Coverage on the walls**: every rib element (rib cell x height band, roof bands on the arch) is a
  thin panel on the wall face, coloured by quality: green = good (stand-off in the best range and a
  near-perpendicular jet), amber = fair (within reach and the incidence limit), red = uncovered.
* **Stations**: a marker at every spray stop with its boom drawn from the pivot to the centre of
  the targets it sprays.
* **Animation**: the robot drives the route, stops at each station, and the covered surface fills
  in band by band from the floor up (:func:`core.spray.spray_timeline`, model times).
* **Metrics** and **export**: coverage, uncovered metres, stations (and the lower bound), time
  (driving + set-up + spraying), material; the report as JSON, the stations as CSV.

Edits re-run it: when the studio re-plans after an edit, the coverage is recomputed from the new
plan, and so it is when a spray parameter or the route changes. Every value the tab sends goes
through :class:`core.spray.SprayParams` on the server. Nodes live under ``/sp/ext/spray``; state in ``session.extras["spray"]`` (the :class:`SprayPanel`).
"""

from __future__ import annotations

import html
import threading
import time
import traceback
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from viser import BatchedMeshHandle, Icon, LineSegmentsHandle

from spraypath.core.robot import RobotParams

from ..anim.player import BackgroundTask, Player, Ticker
from ..anim.player import md_escape as _md
from ..anim.draw import layer_z
from ..mapfiles import safe_stem
from ..scene.meshing import polyline_segments, yaw_quat
from . import scene_of

if TYPE_CHECKING:
    from viser import (GuiButtonGroupHandle, GuiButtonHandle, GuiCheckboxHandle, GuiDropdownHandle, GuiEvent, GuiHtmlHandle,
                       GuiMarkdownHandle, GuiNumberHandle, GuiSliderHandle, GuiVector2Handle, SceneNodeHandle)
    from viser._gui_handles import GuiProgressBarHandle

    from spraypath.core.grid import GridMap
    from spraypath.core.spray import CoverageResult, PassResult, SprayParams, SprayPlan, SprayTimeline

    from ..plan_service import PlanOutcome
    from ..session import MapState, Session

TAB = "Spray"
ORDER = 10

ROOT = "/sp/ext/spray"
ROUTES = {"transit": "Transit path (the plan)", "standoff": "Spray pass at the best stand-off (there and back)"}
GOOD_RGB = (46, 184, 92)
FAIR_RGB = (236, 176, 36)
MISS_RGB = (214, 40, 40)
PENDING_RGB = (150, 142, 132)
PATH_RGB = (80, 200, 255)
STATION_RGB = (255, 140, 30)


@dataclass(frozen=True)
class SprayRun:
    """One computed spray analysis (everything the panel draws and exports)."""

    grid: GridMap
    route: str
    coverage: CoverageResult
    plan: SprayPlan
    timeline: SprayTimeline
    report: dict[str, Any]
    """The JSON report (:func:`core.spray.spray_report`): a JSON document, its values of any JSON type."""
    csv: str
    elapsed_s: float
    pass_result: PassResult | None = None
    transit_plan: SprayPlan | None = None


def compute_spray(grid: GridMap, path_m: np.ndarray, params: SprayParams, route: str, *,
                  robot: RobotParams | None = None) -> SprayRun:
    """The core's spray analysis of ``path_m`` on ``grid`` for the tab's ``robot`` (off the event
    loop), through the front door (:func:`core.api.spray`)."""
    from spraypath.core.api import Problem, spray
    from spraypath.core.spray import spray_timeline, stations_csv

    t0 = time.perf_counter()
    if route not in ROUTES:
        raise ValueError(f"route must be one of {', '.join(ROUTES)}, got {route!r}")
    p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    problem = Problem.for_path(grid, p, robot=robot if robot is not None else RobotParams())
    sprayed = spray(problem, path_m=p, params=params, route=route)
    cov, plan = sprayed.coverage, sprayed.stations
    tl = spray_timeline(cov, plan)
    return SprayRun(grid, route, cov, plan, tl, sprayed.to_dict(), stations_csv(cov, plan), time.perf_counter() - t0,
                    sprayed.passed, sprayed.transit_stations)


def element_boxes(cov: CoverageResult, res: float, *, thickness_m: float = 0.03, lift_m: float = 0.012) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Instances of a unit box (x, y in [-0.5, 0.5], z in [0, 1]) that tile the wall faces: one per
    element ``r * B + b``. Returns ``(positions (E, 3), wxyzs (E, 4), scales (E, 3))``: local x along
    the rib, z along the band's profile chord, y out of the wall; ``lift_m`` off the face."""
    from scipy.spatial.transform import Rotation

    surf = cov.surfaces
    R, B = len(surf.cells), surf.n_bands
    n_rib = np.column_stack([cov.normal_m, np.zeros(R)])
    n_roof = np.column_stack([cov.roof_normal_m, np.zeros(R)])
    face = np.column_stack([cov.face_m, np.zeros(R)])
    width = np.maximum(surf.length_m, 0.5 * res)  # a cell touching the roadway only at a corner: a small panel
    pos = np.zeros((R, B, 3))
    rot = np.zeros((R, B, 3, 3))
    scl = np.zeros((R, B, 3))
    for b, band in enumerate(surf.bands):
        n = n_roof if band.kind == "roof" else n_rib
        t = np.column_stack([-n[:, 1], n[:, 0], np.zeros(R)])
        p0 = face + band.inward_lo_m * n + np.array([0, 0, band.z_lo_m]) + lift_m * n
        p1 = face + band.inward_hi_m * n + np.array([0, 0, band.z_hi_m]) + lift_m * n
        c = p1 - p0
        L = np.linalg.norm(c, axis=1)
        z = c / np.maximum(L, 1e-9)[:, None]
        y = np.cross(z, t)
        y /= np.maximum(np.linalg.norm(y, axis=1), 1e-9)[:, None]
        x = np.cross(y, z)
        rot[:, b] = np.stack([x, y, z], axis=2)
        pos[:, b] = p0
        scl[:, b] = np.column_stack([width, np.full(R, thickness_m), L])
    q = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat() if R else np.zeros((0, 4))  # x, y, z, w
    wxyz = np.column_stack([q[:, 3], q[:, :3]]) if R else np.zeros((0, 4))
    return pos.reshape(-1, 3), wxyz, scl.reshape(-1, 3)


def element_colours(cov: CoverageResult, done: np.ndarray | None = None) -> np.ndarray:
    """``(E, 3)`` uint8: quality colours of the sprayed elements (all covered ones when ``done``
    is None), the wall's grey for covered-but-not-yet-sprayed, red for uncovered."""
    q = cov.quality.ravel()
    col = np.empty((len(q), 3), np.uint8)
    col[:] = MISS_RGB
    cov_mask = q > 0
    col[cov_mask] = PENDING_RGB
    show = cov_mask if done is None else (done & cov_mask)
    col[show & (q == 2)] = GOOD_RGB
    col[show & (q == 1)] = FAIR_RGB
    return col


def metrics_html(run: SprayRun) -> str:
    r = run.report
    c = run.coverage
    p = run.plan
    rows = [
        ("Coverage (rib length)", f"{r['coverage']:.1%}", f"{r['covered_length_m']:.1f} of {r['wall_length_m']:.1f} m"),
        ("Coverage (area)", f"{r['area_coverage']:.1%}", f"{r['covered_area_m2']:.0f} of {r['area_m2']:.0f} m²"),
        ("Good quality", f"{r['good_area_fraction']:.1%}", "of the covered area"),
        ("Uncovered", f"{r['uncovered_length_m']:.1f} m", f"{len(r['uncovered'])} stretches"),
        ("Stations", f"{len(p.stations)}", f"lower bound {p.lower_bound}"),
        ("Time", f"{p.time_s / 60:.1f} min", f"drive {p.drive_s / 60:.1f} + set-up {p.setup_s / 60:.1f} + spray {p.spray_s / 60:.1f}"),
        ("Material", f"{p.material_m3:.2f} m³", f"{c.params.layer_thickness_m * 1000:.0f} mm layer, {c.params.rebound_fraction:.0%} rebound"),
        ("Route", f"{c.path_length_m:.1f} m", ROUTES[run.route].split(" (")[0].lower()),
    ]
    body = "".join(f"<tr><td style='opacity:.75;padding-right:6px'>{html.escape(a)}</td><td><b>{html.escape(b)}</b></td>"
                   f"<td style='opacity:.65;padding-left:6px'>{html.escape(d)}</td></tr>" for a, b, d in rows)
    bands = " · ".join(f"{html.escape(k)} {v:.0%}" for k, v in r["band_coverage"].items())
    cmp = ""
    if "compare" in r:
        t, s = r["compare"]["transit"], r["compare"]["standoff"]
        cmp = ("<table style='margin-top:4px'><tr><th></th><th>transit</th><th>stand-off pass</th></tr>"
               f"<tr><td>coverage</td><td>{t['coverage']:.1%}</td><td>{s['coverage']:.1%}</td></tr>"
               f"<tr><td>good</td><td>{t['good_area_fraction']:.1%}</td><td>{s['good_area_fraction']:.1%}</td></tr>"
               f"<tr><td>length</td><td>{t['length_m']:.1f} m</td><td>{s['length_m']:.1f} m</td></tr>"
               f"<tr><td>time</td><td>{t['time_s'] / 60:.0f} min</td><td>{s['time_s'] / 60:.0f} min</td></tr></table>")
    legend = (f"<span style='color:rgb{GOOD_RGB}'>■</span> good &nbsp;<span style='color:rgb{FAIR_RGB}'>■</span> fair "
              f"&nbsp;<span style='color:rgb{MISS_RGB}'>■</span> uncovered &nbsp;<span style='color:rgb{PENDING_RGB}'>■</span> not yet sprayed")
    return (f"<div style='font-size:0.85em'><table>{body}</table><div style='opacity:.8'>by band: {bands}</div>{cmp}"
            f"<div style='margin-top:4px'>{legend}</div></div>")


class SprayHandles:
    """The Spray tab's inputs (typed viser handles). Set once, by :meth:`SprayPanel._build`."""

    route: GuiDropdownHandle
    actions: GuiButtonGroupHandle
    progress: GuiProgressBarHandle
    status: GuiMarkdownHandle
    metrics: GuiHtmlHandle
    play: GuiButtonHandle
    frame: GuiSliderHandle
    caption: GuiHtmlHandle
    reach: GuiVector2Handle
    standoff: GuiVector2Handle
    incidence: GuiSliderHandle
    wall: GuiNumberHandle
    rate: GuiNumberHandle
    setback: GuiNumberHandle
    raise_walls: GuiCheckboxHandle
    auto: GuiCheckboxHandle
    roof: GuiCheckboxHandle
    json: GuiButtonHandle
    csv: GuiButtonHandle


class SprayPanel:
    """The Spray tab of one browser tab (one session)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        gui = session.gui
        assert gui is not None, "panels are built for a live tab (session.gui set)"
        self.gui = gui
        self.scene = scene_of(session)
        self.lock = threading.RLock()
        self.player = Player(fps=12.0)
        self.ticker: Ticker | None = None
        self.task: BackgroundTask | None = None
        self.run: SprayRun | None = None
        self.nodes: dict[str, SceneNodeHandle] = {}
        """The drawn nodes by role: ``walls``/``roof`` (batched meshes), ``route``, ``uncovered``, ``booms``,
        ``jet`` (line segments), ``stations``, ``aims`` (point clouds), ``robot`` (a frame)."""
        self.active = False
        """True once the user computed: later plans (after edits) re-run the analysis."""
        self._closed = False
        self._gui_t = 0.0
        self._build()
        self.player.on_frame(self._on_frame)
        self.player.on_state(self._on_play_state)
        session.on("plan", self._on_plan)
        session.on("state", self._on_state)
        session.extras.setdefault("cleanup", []).append(self.close)

    # ------------------------------------------------------------------ GUI
    def _build(self) -> None:
        from spraypath.core.spray import SprayParams

        d = SprayParams()
        gui = self.gui
        h = SprayHandles()
        self.h = h
        gui.add_markdown("What the planned path lets the robot **spray**: rib and roof coverage on the walls, the "
                         "spray stations, and what is missed. Press **Compute**; edits re-run it.")
        h.route = gui.add_dropdown("Route", tuple(ROUTES.values()), initial_value=ROUTES["transit"],
                                      hint="Spray from the planned path, or from a there-and-back pass that keeps the best "
                                           "stand-off from each rib (compared with the transit path).")
        h.actions = gui.add_button_group("", ("Compute", "Clear"))
        h.progress = gui.add_progress_bar(0.0, animated=True, visible=False, color="orange")
        h.status = gui.add_markdown("_Nothing computed yet._")
        h.metrics = gui.add_html("")
        h.play = gui.add_button("Play", icon=Icon.PLAYER_PLAY, disabled=True, color="orange")
        h.frame = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0, disabled=True)
        h.caption = gui.add_html("")
        with gui.add_folder("Spray parameters", expand_by_default=False):
            h.reach = gui.add_vector2("Reach [m]", d.reach_m, min=(0.0, 0.05), max=(20.0, 20.0), step=0.05,
                                         hint="Nozzle-to-surface distances the jet sprays (min, max).")
            h.standoff = gui.add_vector2("Best stand-off [m]", d.standoff_m, min=(0.0, 0.0), max=(20.0, 20.0), step=0.05,
                                            hint="Practice: ideally 1.0-1.5 m from the surface.")
            h.incidence = gui.add_slider("Max incidence [deg]", min=5.0, max=90.0, step=1.0, initial_value=d.max_incidence_deg,
                                            hint="Largest angle between the jet and the surface normal that still counts.")
            h.wall = gui.add_number("Rib height [m]", d.wall_height_m, min=0.1, max=20.0, step=0.1,
                                       hint="Floor to the roof's spring line; the arch of a generated roadway sits on top.")
            h.rate = gui.add_number("Spray rate [m²/min]", d.spray_rate_m2pmin, min=0.01, max=100.0, step=0.1)
            h.setback = gui.add_number("Boom setback [m]", d.boom_setback_m, min=0.0, max=100.0, step=0.05,
                                       hint="A rectangular robot's boom pivot: this far behind the body's front edge, on its "
                                            "centreline, turned with the heading (a disc robot's pivot does not use it).")
            h.raise_walls = gui.add_checkbox("Draw the walls at the rib height", True,
                                          hint="Sets the 3D walls' height to the rib height so the coverage sits on them.")
            h.auto = gui.add_checkbox("Re-run when the plan changes", True)
            h.roof = gui.add_checkbox("Show the roof bands", True, hint="Shoulder and crown panels on the arch (see-through).")
        with gui.add_folder("Export", expand_by_default=False):
            h.json = gui.add_button("Spray report (JSON)", icon=Icon.DOWNLOAD)
            h.csv = gui.add_button("Spray stations (CSV)", icon=Icon.DOWNLOAD)

        @h.actions.on_click
        def _(e: GuiEvent[GuiButtonGroupHandle]) -> None:
            if e.target.value == "Compute":
                self.start()
            else:
                self.clear()

        @h.play.on_click
        def _(_e: GuiEvent[GuiButtonHandle]) -> None:
            self.toggle_play()

        @h.frame.on_update
        def _(e: GuiEvent[GuiSliderHandle[int]]) -> None:
            if e.client is None:
                return
            self.player.seek(int(h.frame.value))

        def rerun(_e: object) -> None:  # the event of any of the inputs below: not read
            if self.active and self.run is not None and h.auto.value:
                self.start(quiet=True)

        for key in ("route", "reach", "standoff", "incidence", "wall", "rate", "setback"):
            getattr(h, key).on_update(rerun)

        @h.roof.on_update
        def _(_e: GuiEvent[GuiCheckboxHandle]) -> None:
            with self.lock:
                if "roof" in self.nodes:
                    self.nodes["roof"].visible = bool(self.h.roof.value)

        h.json.on_click(lambda _e: self.export("json"))
        h.csv.on_click(lambda _e: self.export("csv"))

    def params(self) -> SprayParams:
        """The SprayParams the tab's inputs ask for; ValueError (shown to the user) if invalid."""
        from spraypath.core.spray import SprayParams

        h = self.h

        def pair(v: tuple[float, float], name: str) -> tuple[float, float]:
            try:
                a, b = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be two numbers") from None
            return (a, b)

        return SprayParams(reach_m=pair(h.reach.value, "Reach"), standoff_m=pair(h.standoff.value, "Best stand-off"),
                           max_incidence_deg=float(h.incidence.value),
                           good_incidence_deg=min(15.0, float(h.incidence.value)),
                           wall_height_m=float(h.wall.value), spray_rate_m2pmin=float(h.rate.value),
                           boom_setback_m=float(h.setback.value))

    def _route(self) -> str:
        v = self.h.route.value
        return next((k for k, lab in ROUTES.items() if lab == v), "transit")

    # ------------------------------------------------------------------ compute
    def _path(self) -> tuple[GridMap, np.ndarray] | None:
        s = self.session
        out = s.plan
        if out is None or not out.success or out.grid is not s.grid:
            return None
        return out.grid, np.asarray(out.path_m, dtype=np.float64)

    def start(self, *, quiet: bool = False) -> BackgroundTask | None:
        """Compute the spray analysis of the current plan off the event loop."""
        s = self.session
        try:
            params = self.params()
        except ValueError as exc:
            s.notify("Spray parameters", str(exc), "warning")
            self.h.status.content = f"✖ {_md(str(exc))}"
            return None
        got = self._path()
        if got is None:
            if not quiet:
                s.notify("Nothing to spray", "Plan a path first (Plan tab), then press Compute.", "warning")
            self.h.status.content = "_Plan a path first; the coverage follows the plan._"
            self.active = True
            return None
        grid, path = got
        route = self._route()
        self.active = True
        if self.h.raise_walls.value and abs(float(s.view.wall_height_m) - params.wall_height_m) > 1e-9:
            s.set_view("wall_height_m", params.wall_height_m)
        if self.task is not None:
            self.task.cancel()

        rp = s.robot  # the robot the user set in the Plan tab (its defaults if none)

        def job(task: BackgroundTask) -> SprayRun:
            task.progress(None, "Computing the spray coverage")
            return compute_spray(grid, path, params, route, robot=rp)

        self.h.progress.visible = True
        self.h.status.content = "… Computing the spray coverage"
        task = BackgroundTask(job, name=f"spray-{s.id}", on_done=self._on_done, on_error=self._on_error, start=False)
        self.task = task
        task.start()
        return task

    def _on_error(self, exc: BaseException) -> None:
        self.h.progress.visible = False
        self.h.status.content = f"✖ {_md(str(exc))}"
        self.session.notify("Spray analysis failed", str(exc), "warning" if isinstance(exc, ValueError) else "error")

    def _on_done(self, run: SprayRun) -> None:
        self.h.progress.visible = False
        try:
            self.show(run)
        except Exception as exc:
            traceback.print_exc()
            self._on_error(exc)

    # ------------------------------------------------------------------ drawing
    def show(self, run: SprayRun) -> None:
        """Draw a computed run: coverage on the walls, route, stations with booms; load the animation."""
        self.player.load(0)
        with self.lock:
            self._drop_nodes()
            cov, g, sc = run.coverage, run.grid, self.scene
            from ..scene.meshing import robot_parts, unit_box

            bv, bf = unit_box()
            pos, wxyz, scl = element_boxes(cov, g.resolution)
            roof = self._roof_mask(cov)
            col = element_colours(cov)
            for key, m, opacity in (("walls", ~roof, None), ("roof", roof, 0.55)):
                if not m.any():
                    continue
                self.nodes[key] = sc.add_batched_meshes_simple(
                    f"{ROOT}/{'coverage' if key == 'walls' else 'roof'}", bv, bf, batched_wxyzs=wxyz[m].astype(np.float32),
                    batched_positions=pos[m].astype(np.float32), batched_scales=scl[m].astype(np.float32),
                    batched_colors=col[m], opacity=opacity, lod="off", flat_shading=True, cast_shadow=False,
                    receive_shadow=False, visible=key == "walls" or bool(self.h.roof.value))
            z = layer_z(g, 2.2)
            self.nodes["route"] = sc.add_line_segments(
                f"{ROOT}/route", polyline_segments(cov.poses[:, :2], z), PATH_RGB, thickness=3.0, thickness_units="screen")
            unc = [p for p in cov.uncovered if len(p) > 1]
            if unc:
                segs = np.concatenate([polyline_segments(p, z) for p in unc])
                self.nodes["uncovered"] = sc.add_line_segments(
                    f"{ROOT}/uncovered", segs, MISS_RGB, thickness=4.0, thickness_units="screen")
            # stations: a marker and the boom from the pivot to its targets' centre
            st = run.plan.stations
            if st:
                piv = self._pivots(np.array([[s_.x_m, s_.y_m, s_.yaw_rad] for s_ in st]), cov)
                aim = np.array([s_.aim_m for s_ in st])
                booms = np.stack([piv, aim], axis=1).astype(np.float32)
                self.nodes["booms"] = sc.add_line_segments(f"{ROOT}/booms", booms, STATION_RGB, thickness=2.0,
                                                           thickness_units="screen")
                r = max(0.08, 0.6 * g.resolution)
                self.nodes["stations"] = sc.add_point_cloud(
                    f"{ROOT}/stations", np.column_stack([piv[:, :2], np.full(len(st), z * 1.5)]).astype(np.float32),
                    colors=STATION_RGB, point_size=r, point_shape="circle")
                self.nodes["aims"] = sc.add_point_cloud(f"{ROOT}/aims", aim.astype(np.float32), colors=(255, 230, 120),
                                                        point_size=r * 0.8, point_shape="circle")
            # the robot for the animation (hidden until played), with its boom and jet
            x, y, yaw = cov.poses[0]
            self.nodes["robot"] = sc.add_frame(f"{ROOT}/robot", show_axes=False, position=(float(x), float(y), 0.0),
                                               wxyz=yaw_quat(float(yaw)), visible=False)
            from spraypath.core.robot import RobotParams

            rb = self.session.params_for(RobotParams)
            for name, v, f, rgb in robot_parts(float(rb.radius_m), length_m=rb.length_m, width_m=rb.width_m,
                                               offset_m=rb.offset_m if rb.length_m is not None else 0.0):
                sc.add_mesh_simple(f"{ROOT}/robot/{name}", v, f, color=rgb, flat_shading=True, cast_shadow=False,
                                   receive_shadow=False)
            self.nodes["jet"] = sc.add_line_segments(f"{ROOT}/jet", np.zeros((2, 2, 3), np.float32) - np.array([0, 0, 10], np.float32),
                                                     (255, 240, 200), thickness=3.0, thickness_units="screen", visible=False)
            self.run = run
        n = run.timeline.n_frames
        fr = self.h.frame
        fr.max = max(1, n - 1)
        fr.value = n - 1 if n else 0  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        fr.disabled = n <= 1
        self.h.play.disabled = n <= 1
        self.h.metrics.content = metrics_html(run)
        self.h.status.content = (f"✔ Spray coverage of the {_md(ROUTES[run.route].split(' (')[0].lower())} on "
                                    f"{_md(run.grid.name or 'the map')} in {run.elapsed_s:.2f} s")
        self.h.caption.content = ""
        self.player.load(n, index=max(0, n - 1))

    @staticmethod
    def _roof_mask(cov: CoverageResult) -> np.ndarray:
        """``(E,)`` True for the roof bands' elements (drawn see-through on their own node)."""
        roof = np.array([b.kind == "roof" for b in cov.surfaces.bands])
        return np.tile(roof, len(cov.surfaces.cells))

    def colours(self) -> np.ndarray:
        """``(E,)`` the colours drawn now, rib and roof nodes together (tests)."""
        assert self.run is not None, "no spray run drawn"
        cov = self.run.coverage
        roof = self._roof_mask(cov)
        out = np.zeros((roof.size, 3), np.uint8)
        walls, roof_node = self._mesh("walls"), self._mesh("roof")
        if walls is not None:
            out[~roof] = np.asarray(walls.batched_colors)
        if roof_node is not None:
            out[roof] = np.asarray(roof_node.batched_colors)
        return out

    def _mesh(self, key: str) -> BatchedMeshHandle | None:
        """The batched-mesh node ``key`` (``walls`` or ``roof``); None if it is not drawn."""
        node = self.nodes.get(key)
        return node if isinstance(node, BatchedMeshHandle) else None

    @staticmethod
    def _pivots(poses: np.ndarray, cov: CoverageResult) -> np.ndarray:
        """``(N, 3)`` the boom pivot [m] at ``poses``: the body-frame pivot the coverage was computed
        with (a rectangle's from its footprint, :func:`core.spray.coverage.boom_pivot_m`), turned
        with each heading, at the boom's height."""
        p = cov.params
        fwd, lat = cov.pivot_body_m if cov.pivot_body_m is not None else (p.boom_forward_m, p.boom_lateral_m)
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        xy = np.column_stack([poses[:, 0] + fwd * c - lat * s, poses[:, 1] + fwd * s + lat * c])
        return np.column_stack([xy, np.full(len(xy), p.boom_height_m)])

    def _on_frame(self, n: int) -> None:
        with self.lock:
            run = self.run
            if run is None or n >= run.timeline.n_frames:
                return
            fr = run.timeline.frames[n]
            cov = run.coverage
            done = np.zeros(cov.covered.size, bool)
            done[run.timeline.order[: fr.done]] = True
            col = element_colours(cov, done)
            roof = self._roof_mask(cov)
            walls, roof_node = self._mesh("walls"), self._mesh("roof")
            if walls is not None:
                walls.batched_colors = col[~roof]
            if roof_node is not None:
                roof_node.batched_colors = col[roof]
            robot = self.nodes.get("robot")
            if robot is not None:
                x, y, yaw = fr.pose
                robot.position = (x, y, 0.0)
                robot.wxyz = yaw_quat(yaw)
                robot.visible = n < run.timeline.n_frames - 1 or self.player.playing
            jet = self.nodes.get("jet")
            if isinstance(jet, LineSegmentsHandle):
                if fr.aim_m is not None:
                    piv = self._pivots(np.array([fr.pose]), cov)[0]
                    jet.points = np.array([[piv, fr.aim_m], [fr.aim_m, fr.aim_m]], np.float32)
                    jet.visible = True
                else:
                    jet.visible = False
        now = time.monotonic()
        if not self.player.playing or now - self._gui_t >= 0.25:
            self._gui_t = now
            self.h.frame.value = n  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
            self.h.caption.content = (
                f"<div style='font-size:0.85em'><b>{html.escape(fr.caption)}</b><br>"
                f"<span style='opacity:.7'>t = {fr.time_s / 60:.1f} min · sprayed {fr.done} of {len(run.timeline.order)} "
                f"elements · frame {n + 1}/{run.timeline.n_frames}</span></div>")

    def _on_play_state(self, playing: bool) -> None:
        b = self.h.play
        b.label = "Pause" if playing else "Play"
        b.icon = Icon.PLAYER_PAUSE if playing else Icon.PLAYER_PLAY

    def play(self) -> None:
        if self.run is None:
            return
        if self.player.at_end:
            self.player.seek(0)
        if self.ticker is None or not self.ticker.alive:
            self.ticker = Ticker(self.player, name=f"spray-ticker-{self.session.id}")
        self.player.play()

    def toggle_play(self) -> None:
        if self.player.playing:
            self.player.pause()
        else:
            self.play()

    def _drop_nodes(self) -> None:
        for h in self.nodes.values():
            try:
                h.remove()
            except Exception:
                pass
        self.nodes.clear()

    def clear(self) -> None:
        self.player.load(0)
        with self.lock:
            self._drop_nodes()
            self.run = None
            self.active = False
        self.h.metrics.content = ""
        self.h.caption.content = ""
        self.h.play.disabled = True
        self.h.frame.disabled = True
        self.h.status.content = "_Cleared._"

    # ------------------------------------------------------------------ session events
    def _on_plan(self, outcome: PlanOutcome | None) -> None:
        if self.active and self.h.auto.value and outcome is not None and getattr(outcome, "success", False):
            self.start(quiet=True)

    def _on_state(self, old: MapState, new: MapState, label: str) -> None:
        if self.run is not None and self.run.grid is not new.grid and not self.session.auto_replan:
            self.h.status.content = "_Map edited: the coverage shown is stale; plan again to re-run it._"

    # ------------------------------------------------------------------ export
    def export_file(self, kind: str) -> tuple[str, bytes]:
        """``(file name, bytes)``: the report as JSON or the stations as CSV; ValueError if none."""
        run = self.run
        if run is None:
            raise ValueError("nothing computed yet: press Compute first")
        stem = f"{safe_stem(run.grid.name, 'spraypath')}-spray-{run.route}"
        if kind == "json":
            from spraypath.core.export import document_to_json as to_json

            return f"{stem}.json", to_json(run.report).encode("utf-8")
        if kind == "csv":
            return f"{stem}-stations.csv", run.csv.encode("utf-8")
        raise ValueError(f"unknown export {kind!r}")

    def export(self, kind: str) -> None:
        try:
            name, data = self.export_file(kind)
        except ValueError as exc:
            self.session.notify("Nothing exported", str(exc), "warning")
            return
        if self.session.client is not None:
            self.session.client.send_file_download(name, data, save_immediately=True)

    def close(self) -> None:
        self._closed = True
        if self.task is not None:
            self.task.cancel()
        if self.ticker is not None:
            self.ticker.cancel()


def build(session: Session) -> SprayPanel:
    panel = SprayPanel(session)
    session.extras["spray"] = panel
    return panel


__all__ = ["SprayPanel", "SprayRun", "compute_spray", "element_boxes", "element_colours", "metrics_html", "build"]
