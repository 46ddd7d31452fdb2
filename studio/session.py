"""Per-browser-tab state: the map being edited, its history, the plan, and a tiny event bus.

A :class:`Session` holds everything one user works on (one per viser client), so two people on
one server never share a map. It knows nothing about viser: the scene layer and the panels
subscribe to its events and draw, and every edit goes through it, which is what makes undo/redo,
autosave and re-plan-on-edit hold for every kind of edit.

Events (``session.on(name, callback)``; callbacks get keyword arguments):

``state``
    The map, start, goal or placed obstacles changed: ``old``, ``new`` (:class:`MapState`),
    ``label`` (what happened, e.g. ``"toggle (3, 4)"``, ``"undo"``).
``plan``
    A plan finished or was cleared: ``outcome`` (:class:`studio.plan_service.PlanOutcome` or None).
``plan_status``
    Planning started, progressed, finished, failed or was cancelled: ``status`` (``"running"``,
    ``"done"``, ``"failed"``, ``"cancelled"``), ``message``, ``progress`` (0..1 or None).
``view``
    A display setting changed: ``key``, ``value`` (see :attr:`Session.view`).
``mode``
    The click mode changed: ``mode``.
``notify``
    Something the user should read: ``title``, ``body``, ``level`` (``"info"``, ``"warning"``,
    ``"error"``).
``robot``
    The robot footprint or the safety profile changed: ``robot`` (:class:`core.robot.RobotParams`),
    ``safety`` (:class:`core.safety.profile.SafetyParams`).

Extensions (the animation and comparison panels) keep their own state in :attr:`Session.extras`
and may define their own event names.
"""

from __future__ import annotations

import hashlib
import math
import re
import secrets
import threading
import time
import traceback
from dataclasses import dataclass, replace
from typing import Any, Callable, Iterable

import numpy as np

from spraypath.core.errors import PlanningError
from spraypath.core.grid import Cell, GridMap
from spraypath.core.robot import RobotParams
from spraypath.core.safety.profile import SafetyParams, safety_model

__all__ = [
    "PlacedObstacle", "MapState", "Session", "MODES", "default_endpoints", "map_warnings", "new_session_id",
    "new_secret", "session_id_from_secret", "secret_digest", "is_secret",
]

MODES = {
    "toggle": "Toggle obstacle",
    "start": "Place start",
    "goal": "Place goal",
    "moving": "Moving obstacle",
    "unknown": "Unknown static obstacle",
    "erase_marker": "Remove placed obstacle",
}
"""Click modes: key -> label shown in the GUI."""


_SECRET = re.compile(r"^[A-Za-z0-9_-]{32,128}$")


def new_secret() -> str:
    """A URL-safe random secret (256 bits): what a browser keeps to reclaim its session."""
    return secrets.token_urlsafe(32)


def is_secret(value: Any) -> bool:
    """True if ``value`` looks like a secret :func:`new_secret` made (a string, 32-128 URL-safe chars)."""
    return isinstance(value, str) and bool(_SECRET.match(value))


def secret_digest(secret: str) -> str:
    """SHA-256 of a secret (hex): what the server stores instead of the secret."""
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def session_id_from_secret(secret: str) -> str:
    """The session id (workspace folder name) a session secret unlocks: 24 hex digits of its
    SHA-256. Ids are shown and stored; secrets only live in the owning browser. Knowing an id
    does not give its secret, so setting a browser's stored value to another session's id (or
    to anything but that session's secret) opens a different, empty session."""
    return "s" + hashlib.sha256(("session:" + secret).encode("utf-8")).hexdigest()[:24]


def new_session_id() -> str:
    """A random id for a session without a browser secret (headless use, tests)."""
    return session_id_from_secret(new_secret())


@dataclass(frozen=True)
class PlacedObstacle:
    """An obstacle the user placed for the DWA stage: it is not in the occupancy grid.

    ``kind="moving"`` moves along ``heading_rad`` at ``speed_mps``; ``kind="unknown"`` is a static
    obstacle the global planner does not know about (the robot discovers it while driving).
    """

    kind: str
    """``"moving"`` or ``"unknown"``."""
    x_m: float
    """Centre x [m], map frame."""
    y_m: float
    """Centre y [m], map frame."""
    radius_m: float = 0.3
    """Footprint radius [m]. Must be > 0."""
    heading_rad: float = 0.0
    """Direction of motion [rad] from +x, counter-clockwise (moving obstacles)."""
    speed_mps: float = 0.0
    """Speed [m/s] along ``heading_rad`` (moving obstacles); >= 0."""

    def __post_init__(self) -> None:
        if self.kind not in ("moving", "unknown"):
            raise ValueError(f"kind must be 'moving' or 'unknown', got {self.kind!r}")
        for name in ("x_m", "y_m", "radius_m", "heading_rad", "speed_mps"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if self.radius_m <= 0:
            raise ValueError(f"radius_m must be > 0 [m], got {self.radius_m!r}")
        if self.speed_mps < 0:
            raise ValueError(f"speed_mps must be >= 0 [m/s], got {self.speed_mps!r}")

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("kind", "x_m", "y_m", "radius_m", "heading_rad", "speed_mps")}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PlacedObstacle":
        return cls(**{k: d[k] for k in ("kind", "x_m", "y_m", "radius_m", "heading_rad", "speed_mps") if k in d})


@dataclass(frozen=True)
class MapState:
    """One undoable snapshot: the grid (immutable), start, goal and the placed obstacles."""

    grid: GridMap
    start: Cell | None = None
    goal: Cell | None = None
    obstacles: tuple[PlacedObstacle, ...] = ()


def _nearest_free(grid: GridMap, target: tuple[float, float], robot: RobotParams | None = None) -> Cell | None:
    """The cell nearest ``target`` that is observed, free and (with ``robot``) roomy enough for its
    footprint; the nearest known free cell if none is; None on a map without free cells."""
    free = grid.known_free
    if robot is not None:
        roomy = free & grid.resolve_unknown("obstacle").footprint_free(robot.radius_m)  # unknown space is no room
        if roomy.any():
            free = roomy
    if not free.any():
        free = ~grid.occupancy
    if not free.any():
        return None
    ys, xs = np.nonzero(free)
    i = int(np.argmin((xs - target[0]) ** 2 + (ys - target[1]) ** 2))
    return (int(xs[i]), int(ys[i]))


def default_endpoints(grid: GridMap, *, robot: RobotParams | None = None) -> tuple[Cell | None, Cell | None]:
    """Start and goal for a freshly loaded map: ``meta["start"/"goal"]`` when they are known free
    cells; else the core's defaults (:func:`core.safety.profile.default_endpoints`); else the
    known free cells nearest the left and right ends of the map's middle row where the robot's
    footprint fits (never in unknown space when a known free cell exists)."""
    robot = robot if robot is not None else RobotParams()
    out: list[Cell | None] = []
    fallback = None
    for i, (key, target) in enumerate((("start", (0.0, grid.height / 2)), ("goal", (grid.width - 1.0, grid.height / 2)))):
        c = grid.meta.get(key)
        try:
            if c is not None:
                cell = (int(c[0]), int(c[1]))
                if grid.is_free(cell) and not grid.unknown[cell[1], cell[0]]:
                    out.append(cell)
                    continue
        except (TypeError, ValueError, IndexError):
            pass
        if fallback is None:
            fallback = _from_core(grid, robot)
        if fallback is not None:
            out.append(fallback[i])
            continue
        out.append(_nearest_free(grid, target, robot))
    if out[0] is not None and out[0] == out[1]:
        out[1] = None
    return out[0], out[1]


def _from_core(grid: GridMap, robot: RobotParams) -> tuple[Cell, Cell] | None:
    from spraypath.core.safety.profile import default_endpoints as core_default_endpoints

    try:
        s, g = core_default_endpoints(grid, robot=robot)
        return (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
    except (ValueError, TypeError, IndexError):
        return None


@dataclass
class ViewSettings:
    """Display toggles; the scene layer reads them, the View panel writes them."""

    walls: bool = True
    roof: bool | None = None
    """None: on for generated roadway maps (they carry their roadways' geometry), off otherwise."""
    robot: bool = True
    grid_lines: bool = True
    wall_height_m: float = 0.0
    """0 = automatic (from the map size)."""
    path_raw: bool = True
    path_repaired: bool = True
    path_smoothed: bool = True
    unsafe: bool = True
    footprint: bool = True
    """The robot's swept footprint along the path (red where it keeps less than radius + margin)."""
    unknown: bool = True
    """Unknown (unmapped) space as a flat dim layer on the floor."""
    overlay_connectivity: bool = False
    overlay_entropy: bool = False
    overlay_clearance: bool = False
    overlay_open_closed: bool = False


class Session:
    """The state of one browser tab. Thread-safe: viser runs callbacks on a thread pool."""

    def __init__(
        self,
        state: MapState,
        *,
        session_id: str | None = None,
        max_history: int | None = None,
    ) -> None:
        self.id = session_id or new_session_id()
        self.lock = threading.RLock()
        self._state = state
        self._past: list[tuple[str, MapState]] = []
        self._future: list[tuple[str, MapState]] = []
        cells = state.grid.width * state.grid.height
        # about 100 MB of occupancy at most: 200 steps up to 500 x 500, 25 at 2000 x 2000
        self.max_history = max_history if max_history is not None else int(max(20, min(200, 1e8 / max(cells, 1))))
        self._handlers: dict[str, list[Callable[..., None]]] = {}
        self._coalesce: str | None = None
        self.mode = "toggle"
        self.view = ViewSettings()
        self.planner = "adaptive"
        """Key of :func:`studio.plan_service.planner_choices` (the core's planner registry)."""
        self.params: dict[str, Any] = {}
        """Parameter objects by planner key (filled by the Plan panel; missing = defaults)."""
        self.auto_replan = True
        self.plan: Any = None
        """The last :class:`studio.plan_service.PlanOutcome` (None before the first plan)."""
        self.plan_count = 0
        """How many plans have finished in this session."""
        self.brush_radius_cells = 0.0
        self.obstacle_radius_m = 0.3
        self.obstacle_speed_mps = 0.5
        self.pending_heading: int | None = None
        """Index of a moving obstacle whose heading the next click sets."""
        self.selection: Any = None
        """Whatever the user selected last (a cell, an obstacle index); free for panels."""
        self.extras: dict[str, Any] = {}
        """Extension state (animation, comparison): key by panel name."""
        self.created_s = time.time()
        self.modified_s = self.created_s
        self.owner: str | None = None
        """:func:`secret_digest` of the browser secret of the tab that made this session: only
        tabs of that browser list it under Saved workspaces."""
        self.share_digests: list[str] = []
        """Digests of the share tokens handed out for this session (a share link opens a copy)."""
        # Runtime handles, set by studio.app for a live browser tab (None when headless):
        self.app: Any = None
        """The :class:`studio.app.StudioApp`."""
        self.client: Any = None
        """The ``viser.ClientHandle`` of this tab."""
        self.gui: Any = None
        """``client.gui``: panels add their inputs here."""
        self.layer: Any = None
        """The :class:`studio.scene.layers.SceneLayer` drawing this session."""
        self.worker: Any = None
        """The :class:`studio.plan_service.PlanWorker` planning for this session."""
        self.workspace: Any = None
        """The :class:`studio.workspace.Workspace` autosaving this session (or None)."""

    # ------------------------------------------------------------------ events
    def on(self, event: str, callback: Callable[..., None]) -> Callable[[], None]:
        """Subscribe ``callback(**payload)`` to ``event``; returns an unsubscribe function."""
        with self.lock:
            self._handlers.setdefault(event, []).append(callback)

        def off() -> None:
            with self.lock:
                if callback in self._handlers.get(event, []):
                    self._handlers[event].remove(callback)

        return off

    def emit(self, event: str, **payload: Any) -> None:
        """Call every subscriber of ``event``. A failing subscriber is reported, never fatal."""
        with self.lock:
            handlers = list(self._handlers.get(event, []))
        for h in handlers:
            try:
                h(**payload)
            except Exception as exc:  # a drawing bug must not lose the user's edit
                traceback.print_exc()
                if event != "notify":
                    self.emit("notify", title="Internal error", body=f"{event}: {exc}", level="error")

    def notify(self, title: str, body: str = "", level: str = "info") -> None:
        self.emit("notify", title=title, body=body, level=level)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> MapState:
        return self._state

    @property
    def grid(self) -> GridMap:
        return self._state.grid

    @property
    def start(self) -> Cell | None:
        return self._state.start

    @property
    def goal(self) -> Cell | None:
        return self._state.goal

    @property
    def obstacles(self) -> tuple[PlacedObstacle, ...]:
        return self._state.obstacles

    @property
    def can_undo(self) -> bool:
        return bool(self._past)

    @property
    def can_redo(self) -> bool:
        return bool(self._future)

    @property
    def history_labels(self) -> list[str]:
        """Labels of the undoable edits, oldest first."""
        return [lab for lab, _ in self._past]

    def apply(self, new: MapState, label: str, *, coalesce: str | None = None) -> bool:
        """Make ``new`` the current state as one undoable edit; False (and nothing happens) if it
        equals the current state. Consecutive edits with the same ``coalesce`` key (one brush
        stroke) form a single undo step."""
        with self.lock:
            old = self._state
            if _same_state(old, new):
                return False
            if coalesce is not None and coalesce == self._coalesce and self._past and not self._future:
                self._past[-1] = (label, self._past[-1][1])
            else:
                self._past.append((label, _lean(old)))
                del self._past[: max(0, len(self._past) - self.max_history)]
            self._coalesce = coalesce
            self._future.clear()
            self._state = new
            self.modified_s = time.time()
        self.emit("state", old=old, new=new, label=label)
        return True

    def replace_state(self, new: MapState, label: str) -> None:
        """Install ``new`` and forget the history (a restored workspace)."""
        with self.lock:
            old = self._state
            self._state = new
            self._past.clear()
            self._future.clear()
        self.emit("state", old=old, new=new, label=label)

    def undo(self) -> bool:
        with self.lock:
            if not self._past:
                return False
            self._coalesce = None
            label, prev = self._past.pop()
            old = self._state
            self._future.append((label, old))
            self._state = prev
            self.modified_s = time.time()
        self.emit("state", old=old, new=prev, label=f"undo {label}")
        return True

    def redo(self) -> bool:
        with self.lock:
            if not self._future:
                return False
            self._coalesce = None
            label, nxt = self._future.pop()
            old = self._state
            self._past.append((label, old))
            self._state = nxt
            self.modified_s = time.time()
        self.emit("state", old=old, new=nxt, label=f"redo {label}")
        return True

    # ------------------------------------------------------------------ edits
    def _protected(self) -> set[Cell]:
        return {c for c in (self.start, self.goal) if c is not None}

    def toggle(self, cell: Cell) -> bool:
        """Flip one cell; refuses (with a notification) to wall in the start or goal."""
        with self.lock:
            g = self.grid
            c = (int(cell[0]), int(cell[1]))
            if not g.in_bounds(c):
                return False
            if c in self._protected():
                self.notify("Cell kept free", f"{c} is the {'start' if c == self.start else 'goal'}; move it first.", "warning")
                return False
            return self.apply(replace(self.state, grid=g.toggled(c)), f"toggle {c}")

    def paint(self, cells: Iterable[Cell] | np.ndarray, obstacle: bool, *, label: str | None = None, stroke: str | None = None) -> int:
        """Make ``cells`` obstacles (or free); start and goal are skipped. Returns cells changed."""
        with self.lock:
            g = self.grid
            c = np.asarray(list(cells) if not isinstance(cells, np.ndarray) else cells, dtype=np.int64).reshape(-1, 2)
            if len(c):
                on = (c[:, 0] >= 0) & (c[:, 0] < g.width) & (c[:, 1] >= 0) & (c[:, 1] < g.height)
                c = c[on]
            if obstacle:
                prot = self._protected()
                if prot and len(c):
                    keep = np.array([(int(x), int(y)) not in prot for x, y in c], dtype=bool)
                    c = c[keep]
            if len(c) == 0:
                return 0
            if obstacle:
                changed = c[~g.occupancy[c[:, 1], c[:, 0]]]
            else:  # erasing also marks unknown cells as observed free
                changed = c[g.occupancy[c[:, 1], c[:, 0]] | g.unknown[c[:, 1], c[:, 0]]]
            if len(changed) == 0:
                return 0
            new = g.with_obstacles(changed) if obstacle else g.with_free(changed)
            what = label or f"{'paint' if obstacle else 'erase'} {len(changed)} cells"
            self.apply(replace(self.state, grid=new), what, coalesce=stroke)
            return int(len(changed))

    def set_start(self, cell: Cell) -> bool:
        return self._set_endpoint("start", cell)

    def set_goal(self, cell: Cell) -> bool:
        return self._set_endpoint("goal", cell)

    def _set_endpoint(self, which: str, cell: Cell) -> bool:
        with self.lock:
            c = (int(cell[0]), int(cell[1]))
            if not self.grid.in_bounds(c):
                return False
            try:
                self.check_endpoint(c, which)
            except PlanningError as exc:
                self.notify(f"{which.capitalize()} not moved", str(exc), "warning")
                return False
            other = self.goal if which == "start" else self.start
            if other == c:
                self.notify(f"{which.capitalize()} not moved", f"{c} is already the {'goal' if which == 'start' else 'start'}.", "warning")
                return False
            return self.apply(replace(self.state, **{which: c}), f"{which} -> {c}")

    def place_obstacle(self, kind: str, xy_m: tuple[float, float], *, heading_rad: float = 0.0) -> int | None:
        """Add a placed obstacle at ``xy_m``; returns its index."""
        with self.lock:
            speed = self.obstacle_speed_mps if kind == "moving" else 0.0
            ob = PlacedObstacle(kind, float(xy_m[0]), float(xy_m[1]), self.obstacle_radius_m, heading_rad, speed)
            if self.apply(replace(self.state, obstacles=self.obstacles + (ob,)), f"place {kind} obstacle"):
                return len(self.obstacles) - 1
            return None

    def update_obstacle(self, index: int, **changes: Any) -> bool:
        with self.lock:
            obs = list(self.obstacles)
            if not 0 <= index < len(obs):
                return False
            obs[index] = replace(obs[index], **changes)
            return self.apply(replace(self.state, obstacles=tuple(obs)), f"edit obstacle {index}")

    def remove_obstacle(self, index: int) -> bool:
        with self.lock:
            obs = list(self.obstacles)
            if not 0 <= index < len(obs):
                return False
            del obs[index]
            return self.apply(replace(self.state, obstacles=tuple(obs)), f"remove obstacle {index}")

    def nearest_obstacle(self, xy_m: np.ndarray, *, within_m: float) -> int | None:
        """Index of the placed obstacle nearest ``xy_m`` if closer than ``within_m``."""
        if not self.obstacles:
            return None
        d = [float(np.hypot(*(o.xy - np.asarray(xy_m)))) for o in self.obstacles]
        i = int(np.argmin(d))
        return i if d[i] <= within_m else None

    def clear(self) -> bool:
        """Remove every obstacle cell and placed obstacle (one undoable edit)."""
        with self.lock:
            g = self.grid
            return self.apply(MapState(g.with_occupancy(np.zeros(g.shape, bool)), self.start, self.goal, ()), "clear")

    def load(self, grid: GridMap, label: str, *, keep_endpoints: bool = False) -> bool:
        """Replace the map (undoable); start and goal from the map's meta unless kept and valid.
        The map's ``meta["warnings"]`` (e.g. SLAM grey read as free) become notices."""
        with self.lock:
            s, g = default_endpoints(grid, robot=self.robot)
            if keep_endpoints and self.start is not None and grid.is_free(self.start):
                s = self.start
            if keep_endpoints and self.goal is not None and grid.is_free(self.goal) and self.goal != s:
                g = self.goal
            done = self.apply(MapState(grid, s, g, ()), label)
        if done:
            for w in map_warnings(grid):
                self.notify("Map warning", w, "warning")
        return done

    # ------------------------------------------------------------------ robot and safety
    @property
    def robot(self) -> RobotParams:
        """The robot every plan of this tab uses (the Plan tab's Robot section)."""
        return self.params_for(RobotParams)

    @property
    def safety(self) -> SafetyParams:
        """The safety profile and unknown policy every plan of this tab uses (default: robot)."""
        return self.params_for(SafetyParams)

    def set_robot(self, robot: RobotParams | None = None, safety: SafetyParams | None = None) -> bool:
        """Change the robot and/or the safety profile; emits ``robot`` and returns True if either
        changed (the Plan tab re-plans)."""
        with self.lock:
            r = self.robot if robot is None else robot
            sp = self.safety if safety is None else safety
            if not isinstance(r, RobotParams) or not isinstance(sp, SafetyParams):
                raise ValueError("set_robot needs a RobotParams and a SafetyParams")
            if r == self.robot and sp == self.safety:
                return False
            self.params[RobotParams.__name__] = r
            self.params[SafetyParams.__name__] = sp
            self.modified_s = time.time()
        self.emit("robot", robot=r, safety=sp)
        return True

    def safety_model(self, grid: GridMap | None = None):
        """The core's :class:`~core.safety.profile.SafetyModel` of ``grid`` (default: the current
        map) for this tab's robot and profile (cached on the immutable grid)."""
        return safety_model(self.grid if grid is None else grid, safety=self.safety, robot=self.robot)

    def check_endpoint(self, cell: Cell, which: str) -> Cell:
        """``cell`` if the robot may start/end there, else the core's
        :class:`~core.errors.PlanningError` (off the map, a wall, unknown, no room for the footprint)."""
        m = self.safety_model()
        return m.check_endpoint(cell, name=which, grid=self.grid if self.safety.unknown == "obstacle" else m.map_grid)

    # ------------------------------------------------------------------ view / mode
    def set_view(self, key: str, value: Any) -> None:
        if not hasattr(self.view, key):
            raise KeyError(f"unknown view setting {key!r}")
        if getattr(self.view, key) == value:
            return
        setattr(self.view, key, value)
        self.emit("view", key=key, value=value)

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; one of {', '.join(MODES)}")
        self.mode = mode
        self.pending_heading = None
        self.emit("mode", mode=mode)

    def params_for(self, params_cls: type | None) -> Any:
        """The parameter object the user set for ``params_cls`` (its defaults if none)."""
        if params_cls is None:
            return None
        p = self.params.get(params_cls.__name__)
        return p if isinstance(p, params_cls) else params_cls()

    def request_plan(self) -> bool:
        """Queue a plan of the current state on :attr:`worker`; False if there is nothing to
        plan (no worker, or no start/goal)."""
        from .plan_service import PlanRequest, planner_choices

        if self.worker is None:
            return False
        with self.lock:
            st = self.state
            if st.start is None or st.goal is None:
                self.notify("Nothing to plan", "Place a start and a goal first.", "warning")
                return False
            choice = planner_choices().get(self.planner)
            params = self.params_for(choice.params_cls if choice else None)
            req = PlanRequest(self.planner, st.grid, st.start, st.goal, params, robot=self.robot, safety=self.safety)
        self.worker.submit(req)
        return True

    def set_plan(self, outcome: Any) -> None:
        self.plan = outcome
        self.plan_count += 1
        self.emit("plan", outcome=outcome)


_DERIVED = ("clearance_cells", "clearance_m", "inner_ring_entropy", "obstacle_centres_m", "_obstacle_tree",
            "square_clearance_cells", "square_clearance_m", "_footprint_free", "_safety_models", "_resolved")


def _lean(st: MapState) -> MapState:
    """``st`` for the undo stack: on a big map, drop the grid's cached derived fields (clearance,
    entropy, KD-tree: ~20 bytes per cell), which the grid recomputes if it becomes current again."""
    g = st.grid
    if g.width * g.height >= 250_000:
        for k in _DERIVED:
            g.__dict__.pop(k, None)
    return st


def _same_state(a: MapState, b: MapState) -> bool:
    if a.start != b.start or a.goal != b.goal or a.obstacles != b.obstacles:
        return False
    ga, gb = a.grid, b.grid
    if ga is gb:
        return True
    return (
        ga.shape == gb.shape
        and ga.resolution == gb.resolution
        and ga.origin == gb.origin
        and ga.yaw_rad == gb.yaw_rad
        and bool(np.array_equal(ga.occupancy, gb.occupancy))
        and bool(np.array_equal(ga.unknown, gb.unknown))
    )


def map_warnings(grid: GridMap) -> list[str]:
    """The loader's warnings about ``grid`` (``meta["warnings"]``) as strings."""
    w = grid.meta.get("warnings")
    if isinstance(w, str):
        return [w]
    if isinstance(w, (list, tuple)):
        return [str(x) for x in w if str(x).strip()]
    return []
