"""The world the robot tracks its path in: the map it knows, and what it does not know yet.

* **Known map**: the planning GridMap. The DWA reads its :class:`~core.clearance.ClearanceField`.
* **Unknown static obstacles**: cells that are obstacles in the true world but free on the known
  map. A cell is *sensed* once any point of its square lies within ``sensor_range_m`` of the robot's
  centre (an omnidirectional range sensor; no occlusion, docs/paper-notes.md "Sec 4.4 scenario").
  Sensed cells enter the known map through ``GridMap.with_obstacles`` (a new grid; its clearance and
  the DWA's field are updated locally and exactly) and the simulator re-plans if the rest of the
  path is now blocked or too close.
* **Moving obstacles**: discs with a radius that either move at constant velocity and bounce off
  the true map's obstacles and edges ("bounce"), or run along waypoints at a constant speed,
  back and forth or in a loop ("waypoints"), or wander like pedestrians: bounce motion whose speed
  and heading are redrawn at random times from the mover's own seed ("wander", Sec 4.6.2). The
  robot knows a mover's position and velocity while
  the mover's disc is within ``sensor_range_m``; it predicts it at constant velocity. A mover
  yields to the robot (waits) as the world says (``movers_yield``) unless its own ``yields`` says
  otherwise (the robustness sweep's pedestrians do not yield).
* **Small obstacles**: static discs no grid holds (``small_obstacles``, Sec 4.6.2's < 10 cm),
  seen only within ``small_detect_m``; true static obstacles for contacts
  (:meth:`World.true_static_clearance`).

:class:`World` is the frozen description; :class:`WorldState` is the mutable state the simulator
steps. Everything is deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import OffMap
from ..grid import GridMap
from ..clearance.field import clearance_field
from ..params import check_number

__all__ = ["MovingObstacle", "World", "WorldState"]


def _xy(value, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be two finite numbers (x, y) [m], got {value!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MovingObstacle:
    """A moving disc: constant velocity with bounces, or along waypoints."""

    position_m: tuple[float, float]
    """Start position [m] (with waypoints: ignored, the first waypoint is the start)."""
    velocity_mps: tuple[float, float] = (0.0, 0.0)
    """Velocity [m/s] for "bounce" motion."""
    radius_m: float = 0.3
    """Disc radius [m]. Must be > 0."""
    waypoints_m: tuple[tuple[float, float], ...] = ()
    """Polyline [m] for "waypoints" motion (>= 2 points); empty = "bounce" motion."""
    speed_mps: float = 0.0
    """Speed [m/s] along the waypoints. Must be >= 0."""
    repeat: str = "pingpong"
    """Waypoints: "pingpong" (back and forth), "cycle" (last -> first -> ...) or "once" (stop at
    the last waypoint)."""
    phase_s: float = 0.0
    """Waypoints: time [s] already travelled along the waypoints at t = 0 (where it starts)."""
    start_time_s: float = 0.0
    """Time [s] before which the obstacle stands still. Must be >= 0."""
    wander_seed: int | None = None
    """Not None: "wander" motion (a pedestrian, paper Sec 4.6.2): bounce motion whose speed and
    heading are redrawn from ``numpy.random.default_rng(wander_seed)`` at random times; the first
    heading is ``velocity_mps``'s direction (random when it is zero). None: constant velocity."""
    wander_speed_mps: tuple[float, float] = (0.5, 1.5)
    """Wander: range [m/s] the speed is drawn from (uniform). Paper Sec 4.6.2: 0.5-1.5 m/s."""
    wander_turn_s: tuple[float, float] = (1.0, 4.0)
    """Wander: range [s] of the time between two changes of speed and direction (uniform). > 0."""
    wander_turn_rad: float = math.pi
    """Wander: largest |heading change| [rad] at a change (uniform in [-this, this]). In [0, pi]."""
    yields: bool | None = None
    """Does this mover wait rather than step into the robot's disc or stopping corridor? None:
    as the world says (:attr:`World.movers_yield`); False: it walks on regardless (a pedestrian who
    does not look, Sec 4.6.2)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", tuple(float(v) for v in _xy(self.position_m, "position_m")))
        object.__setattr__(self, "velocity_mps", tuple(float(v) for v in _xy(self.velocity_mps, "velocity_mps")))
        check_number("radius_m", self.radius_m, lo=0.0, lo_open=True, unit="m")
        check_number("speed_mps", self.speed_mps, lo=0.0, unit="m/s")
        check_number("phase_s", self.phase_s, lo=0.0, unit="s")
        check_number("start_time_s", self.start_time_s, lo=0.0, unit="s")
        wp = tuple(tuple(float(v) for v in _xy(p, "waypoints_m[i]")) for p in self.waypoints_m)
        if self.repeat not in ("pingpong", "cycle", "once"):
            raise ValueError(f"repeat must be 'pingpong', 'cycle' or 'once', got {self.repeat!r}")
        if len(wp) == 1:
            raise ValueError("waypoints_m needs at least 2 points (or none for bounce motion)")
        object.__setattr__(self, "waypoints_m", wp)
        if self.wander_seed is not None:
            ws = self.wander_seed
            if isinstance(ws, bool) or not isinstance(ws, (int, np.integer)) or ws < 0:
                raise ValueError(f"wander_seed must be an integer >= 0 or None, got {ws!r}")
            if wp:
                raise ValueError("a wandering mover takes no waypoints_m")
            object.__setattr__(self, "wander_seed", int(ws))
        for name in ("wander_speed_mps", "wander_turn_s"):
            try:
                a, b = (float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a pair (low, high), got {getattr(self, name)!r}") from None
            lo = 0.0
            if not (math.isfinite(a) and math.isfinite(b)) or a < lo or a > b or (name == "wander_turn_s" and a <= 0):
                raise ValueError(f"{name} must satisfy {'0 <' if name == 'wander_turn_s' else '0 <='} low <= high, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, (a, b))
        check_number("wander_turn_rad", self.wander_turn_rad, lo=0.0, hi=math.pi, unit="rad")
        if self.yields is not None and not isinstance(self.yields, (bool, np.bool_)):
            raise ValueError(f"yields must be True, False or None, got {self.yields!r}")

    @property
    def mode(self) -> str:
        """"waypoints", "wander" or "bounce"."""
        if self.waypoints_m:
            return "waypoints"
        return "wander" if self.wander_seed is not None else "bounce"

    @cached_property
    def _route(self) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(self.waypoints_m, dtype=np.float64)
        if self.repeat == "cycle":
            p = np.vstack([p, p[:1]])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        return p, s

    def route_state(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Waypoint motion: position [m] and velocity [m/s] after ``t_s`` of its own clock (closed
        form; the clock is the simulation time unless the mover has waited for the robot)."""
        p, s = self._route
        total = float(s[-1])
        moving = t_s >= self.start_time_s
        d = self.phase_s * self.speed_mps + max(0.0, t_s - self.start_time_s) * self.speed_mps
        if total <= 0.0:
            return p[0].copy(), np.zeros(2)
        direction = 1.0
        if self.repeat == "cycle":
            d = d % total
        elif self.repeat == "once":
            if d >= total:
                return p[-1].copy(), np.zeros(2)
        else:
            d = d % (2.0 * total)
            if d > total:
                d, direction = 2.0 * total - d, -1.0
        i = min(int(np.searchsorted(s, d, side="right")) - 1, len(p) - 2)
        seg = p[i + 1] - p[i]
        L = float(s[i + 1] - s[i])
        u = (d - s[i]) / L if L > 0 else 0.0
        vel = direction * seg / L * self.speed_mps if (L > 0 and moving) else np.zeros(2)
        return p[i] + u * seg, vel


@dataclass(frozen=True, eq=False)
class World:
    """The true world: the known map plus unknown static cells and moving obstacles."""

    known: GridMap
    """The planning map (what the robot knows at the start)."""
    unknown_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    """``(N, 2)`` ``[x, y]`` cells that are obstacles in the true world but free on ``known``."""
    movers: tuple[MovingObstacle, ...] = ()
    """The moving obstacles."""
    sensor_range_m: float = 5.0
    """Range [m] within which unknown cells and movers are seen (from the robot's centre). Ours
    (a typical 2-D lidar in a tunnel). Must be > 0."""
    movers_yield: bool = True
    """A mover pauses instead of stepping into the robot's disc (a person does not walk into a
    machine), so a collision always means the robot drove into something. False: movers are blind."""
    yield_patience_s: float = 2.0
    """After waiting this long [s] for the robot a mover turns round (back-and-forth routes and
    bouncing movers), which ends a stand-off in a narrow roadway. Must be > 0."""
    small_obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """``(M, 3)`` ``[x_m, y_m, radius_m]``: small static discs (stones, bolts, hoses; Sec 4.6.2's
    obstacles under 10 cm) that no grid map holds. They are true static obstacles (a contact is
    a static collision, measured disc to disc) and are seen only within ``small_detect_m``."""
    small_detect_m: float = 1.0
    """Range [m] (robot centre to the disc's edge) within which a small obstacle is detected; once
    detected, the cells its disc overlaps enter the known map. Must be > 0."""

    def __post_init__(self) -> None:
        if not isinstance(self.known, GridMap):
            raise ValueError(f"known must be a GridMap, got {type(self.known).__name__}")
        c = np.asarray(self.unknown_cells, dtype=np.int64).reshape(-1, 2)
        if len(c):
            bad = (c[:, 0] < 0) | (c[:, 0] >= self.known.width) | (c[:, 1] < 0) | (c[:, 1] >= self.known.height)
            if bad.any():
                raise OffMap(f"unknown cell {tuple(c[bad][0])} is off the map")
            c = np.unique(c, axis=0)
            c = c[~self.known.occupancy[c[:, 1], c[:, 0]]]  # already known: nothing to discover
        c.setflags(write=False)
        object.__setattr__(self, "unknown_cells", c)
        movers = tuple(self.movers)
        for m in movers:
            if not isinstance(m, MovingObstacle):
                raise ValueError(f"movers must be MovingObstacle, got {type(m).__name__}")
        object.__setattr__(self, "movers", movers)
        check_number("sensor_range_m", self.sensor_range_m, lo=0.0, lo_open=True, unit="m")
        check_number("yield_patience_s", self.yield_patience_s, lo=0.0, lo_open=True, unit="s")
        check_number("small_detect_m", self.small_detect_m, lo=0.0, lo_open=True, unit="m")
        so = np.asarray(self.small_obstacles, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(so).all() or (so[:, 2] <= 0).any():
            raise ValueError("small_obstacles must be finite (M, 3) rows [x_m, y_m, radius_m] with radius_m > 0")
        so = so.copy()
        so.setflags(write=False)
        object.__setattr__(self, "small_obstacles", so)

    @cached_property
    def true_grid(self) -> GridMap:
        """The known map with the unknown static cells added (used for collisions and bounces; the
        small obstacles are not cells: :meth:`true_static_clearance` adds them)."""
        return self.known.with_obstacles(self.unknown_cells)

    def true_static_clearance(self, points_m: np.ndarray) -> np.ndarray | float:
        """Exact distance [m] from points to the true static world: the obstacle squares of
        :attr:`true_grid` (``GridMap.clearance_at``) and the small obstacles' discs."""
        c = self.true_grid.clearance_at(points_m)
        so = self.small_obstacles
        if not len(so):
            return c
        p = np.asarray(points_m, dtype=np.float64)
        d = (np.hypot(p[..., None, 0] - so[:, 0], p[..., None, 1] - so[:, 1]) - so[:, 2]).min(axis=-1)
        return np.minimum(c, d) if np.ndim(c) else float(min(float(c), float(d)))

    def mover_yields(self, i: int) -> bool:
        """Does mover ``i`` yield to the robot (its own :attr:`MovingObstacle.yields`, else the world's)?"""
        y = self.movers[i].yields
        return self.movers_yield if y is None else bool(y)

    def initial_state(self) -> "WorldState":
        """A fresh :class:`WorldState` at t = 0."""
        return WorldState(self)


class WorldState:
    """Mutable world state: time, mover positions and velocities, which unknown cells are sensed."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.t_s = 0.0
        k = len(world.movers)
        self._clock = np.zeros(k)  # waypoint movers: own clock, which stops while they wait
        self._waited = np.zeros(k)  # how long each has been waiting for the robot [s]
        self.positions = np.zeros((k, 2))
        self.velocities = np.zeros((k, 2))
        for i, m in enumerate(world.movers):
            if m.mode == "waypoints":
                self.positions[i], self.velocities[i] = m.route_state(0.0)
            else:
                self.positions[i] = m.position_m
                self.velocities[i] = m.velocity_mps if m.start_time_s <= 0.0 else (0.0, 0.0)
        self._bounce_v = np.array([m.velocity_mps for m in world.movers], dtype=np.float64).reshape(k, 2)
        # wandering movers: their own generator, speed/heading redrawn at random times
        self._rngs: dict[int, np.random.Generator] = {}
        self._next_turn = np.full(k, math.inf)
        for i, m in enumerate(world.movers):
            if m.mode != "wander":
                continue
            rng = np.random.default_rng(m.wander_seed)
            v0 = np.asarray(m.velocity_mps)
            heading = math.atan2(v0[1], v0[0]) if np.hypot(*v0) > 0 else rng.uniform(-math.pi, math.pi)
            speed = rng.uniform(*m.wander_speed_mps)
            self._bounce_v[i] = speed * np.array([math.cos(heading), math.sin(heading)])
            if m.start_time_s <= 0.0:
                self.velocities[i] = self._bounce_v[i]
            self._next_turn[i] = m.start_time_s + rng.uniform(*m.wander_turn_s)
            self._rngs[i] = rng
        self._yields = [world.mover_yields(i) for i in range(k)]
        self.sensed = np.zeros(len(world.unknown_cells), dtype=bool)
        self.small_sensed = np.zeros(len(world.small_obstacles), dtype=bool)
        c = world.unknown_cells
        self._cell_lo = world.known.cell_to_world(c) - 0.5 * world.known.resolution if len(c) else np.zeros((0, 2))
        self._cell_hi = self._cell_lo + world.known.resolution
        g = world.true_grid
        self._lo = np.asarray(g.origin, dtype=np.float64)
        self._hi = self._lo + np.asarray(g.size_m)
        # the true map's field for bounces: the known map's, updated locally (no rebuild)
        self._true_field = (clearance_field(world.known).with_obstacles(world.unknown_cells)
                            if any(m.mode != "waypoints" for m in world.movers) else None)
        self._hint = np.full(k, -math.inf)  # exact clearance at _hint_at (bounce and wander movers)
        self._hint_at = self.positions.copy()

    @property
    def radii(self) -> np.ndarray:
        """``(K,)`` mover radii [m]."""
        return np.array([m.radius_m for m in self.world.movers], dtype=np.float64)

    def _blocked(self, p: np.ndarray, r: float, i: int = -1) -> bool:
        if (p - r < self._lo).any() or (p + r > self._hi).any():
            return True
        assert self._true_field is not None  # built whenever a mover bounces or wanders
        if i >= 0:
            # clearance is 1-Lipschitz: the last exact value less the distance moved since bounds it
            moved = float(math.hypot(p[0] - self._hint_at[i, 0], p[1] - self._hint_at[i, 1]))
            if self._hint[i] - moved >= r:
                return False
            c = float(self._true_field.at(p))
            self._hint[i], self._hint_at[i] = c, p
            return c < r
        return bool(self._true_field.at(p, far_m=r) < r)

    def _hits_robot(self, p: np.ndarray, old: np.ndarray, r: float, robot, i: int = -1) -> bool:
        """Would stepping from ``old`` to ``p`` enter the robot's disc or its stopping corridor?
        (Always False for a mover that does not yield.)"""
        if robot is None or not (self._yields[i] if i >= 0 else self.world.movers_yield):
            return False
        a, b, rr = robot
        reach = r + rr + 0.02
        d_new = _seg_dist(p, a, b)
        return bool(d_new < reach and d_new <= _seg_dist(old, a, b))

    def step(self, dt_s: float, robot_xy: np.ndarray | None = None, robot_radius_m: float = 0.0, *,
             robot_yaw_rad: float = 0.0, robot_stop_m: float = 0.0) -> None:
        """Advance the movers by ``dt_s``.

        Yielding movers (``World.movers_yield``) wait rather than step into the robot's disc or
        the corridor it needs to stop in (``robot_stop_m`` along ``robot_yaw_rad``): a person does
        not step in front of a braking machine.
        """
        t1 = self.t_s + dt_s
        robot = None
        if robot_xy is not None:
            a = np.asarray(robot_xy, dtype=np.float64)
            b = a + robot_stop_m * np.array([math.cos(robot_yaw_rad), math.sin(robot_yaw_rad)])
            robot = (a, b, robot_radius_m)
        for i, m in enumerate(self.world.movers):
            if m.mode == "waypoints":
                p, v = m.route_state(self._clock[i] + dt_s)
                if self._hits_robot(p, self.positions[i], m.radius_m, robot, i):
                    self.velocities[i] = 0.0  # waits; its route clock stops
                    self._waited[i] += dt_s
                    if self._waited[i] >= self.world.yield_patience_s and m.repeat == "pingpong" and m.speed_mps > 0:
                        # tired of waiting: turn round where it stands (mirror its route distance)
                        total = float(m._route[1][-1])
                        d = ((m.phase_s + self._clock[i]) * m.speed_mps) % (2.0 * total)
                        period = 2.0 * total / m.speed_mps
                        self._clock[i] = ((2.0 * total - d) / m.speed_mps - m.phase_s) % period
                        self._waited[i] = 0.0
                    continue
                self._waited[i] = 0.0
                self._clock[i] += dt_s
                self.positions[i], self.velocities[i] = p, v
                continue
            if t1 <= m.start_time_s:
                continue
            if i in self._rngs and t1 >= self._next_turn[i]:
                # a pedestrian changes speed and direction (Sec 4.6.2)
                rng = self._rngs[i]
                vv = self._bounce_v[i]
                heading = math.atan2(vv[1], vv[0]) + rng.uniform(-m.wander_turn_rad, m.wander_turn_rad)
                speed = rng.uniform(*m.wander_speed_mps)
                self._bounce_v[i] = speed * np.array([math.cos(heading), math.sin(heading)])
                self._next_turn[i] = t1 + rng.uniform(*m.wander_turn_s)
            v = self._bounce_v[i]
            h = min(dt_s, t1 - m.start_time_s)
            p = self.positions[i]
            cand = p + v * h
            if self._blocked(cand, m.radius_m, i):
                # reflect the component(s) that run into the obstacle, in a fixed order
                for flip in (np.array([-1.0, 1.0]), np.array([1.0, -1.0]), np.array([-1.0, -1.0])):
                    c2 = p + v * flip * h
                    if not self._blocked(c2, m.radius_m, i):
                        v = v * flip
                        cand = c2
                        break
                else:
                    v, cand = -v, p  # boxed in: turn round and wait a step
            self._bounce_v[i] = v
            if self._hits_robot(cand, p, m.radius_m, robot, i):
                self.velocities[i] = 0.0
                self._waited[i] += dt_s
                if self._waited[i] >= self.world.yield_patience_s:
                    self._bounce_v[i] = -v  # turn round
                    self._waited[i] = 0.0
                continue
            self._waited[i] = 0.0
            self.positions[i] = cand
            self.velocities[i] = v
        self.t_s = t1

    def visible_movers(self, xy_m: np.ndarray) -> np.ndarray:
        """``(K', 5)`` ``[x, y, vx, vy, radius]`` of the movers whose disc is within sensor range."""
        if not len(self.positions):
            return np.zeros((0, 5))
        r = self.radii
        d = np.hypot(*(self.positions - np.asarray(xy_m)).T) - r
        keep = d <= self.world.sensor_range_m
        return np.column_stack([self.positions, self.velocities, r])[keep]

    def sense(self, xy_m: np.ndarray) -> np.ndarray:
        """Mark and return the ``(n, 2)`` unknown cells newly within sensor range of ``xy_m``."""
        if not len(self.sensed):
            return np.zeros((0, 2), np.int64)
        new = self.unsensed_in_range(xy_m)
        self.sensed[new] = True
        return self.world.unknown_cells[new]

    def unsensed_in_range(self, xy_m: np.ndarray) -> np.ndarray:
        """Indices into ``world.unknown_cells`` of the cells within sensor range of ``xy_m`` and not
        sensed yet (nothing is marked: a noisy sensor, :mod:`core.control.disturbances`, may miss
        some and :meth:`mark_sensed` the rest)."""
        if not len(self.sensed):
            return np.zeros(0, np.int64)
        q = np.asarray(xy_m, dtype=np.float64)
        delta = np.maximum(np.maximum(self._cell_lo - q, q - self._cell_hi), 0.0)
        return np.flatnonzero((np.hypot(*delta.T) <= self.world.sensor_range_m) & ~self.sensed)

    def small_in_range(self, xy_m: np.ndarray) -> np.ndarray:
        """Indices of the small obstacles within ``small_detect_m`` of ``xy_m`` (centre to the disc's
        edge) not detected yet; they are marked detected."""
        so = self.world.small_obstacles
        if not len(so):
            return np.zeros(0, np.int64)
        q = np.asarray(xy_m, dtype=np.float64)
        d = np.hypot(so[:, 0] - q[0], so[:, 1] - q[1]) - so[:, 2]
        new = np.flatnonzero((d <= self.world.small_detect_m) & ~self.small_sensed)
        self.small_sensed[new] = True
        return new

    def mark_sensed(self, indices: np.ndarray) -> None:
        """Mark unknown cells (indices into ``world.unknown_cells``) as sensed."""
        self.sensed[np.asarray(indices, dtype=np.int64)] = True


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    L2 = float(d @ d)
    u = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((p - a) @ d) / L2))
    return float(math.hypot(*(a + u * d - p)))
