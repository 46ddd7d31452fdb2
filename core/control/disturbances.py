"""Disturbances for the tracking simulation: what threatens real deployment (paper Sec 4.6.2).

The paper's Section 4.4 run is noise-free. Its discussion names what breaks in a real tunnel:
turning-radius deviations of a few centimetres from the differential drive, pedestrians with
random speed (0.5-1.5 m/s) and direction changes that break DWA's constant-velocity prediction
("local oscillation in about 20% of cases"), sensor inaccuracies and actuator delays. Each is a
frozen params dataclass here (units in the field docs, all zero = no disturbance):

* :class:`PoseNoise`: localisation error. The robot plans from an *estimated* pose, the true pose
  plus a first-order Gauss-Markov error (``sigma`` stationary deviation, ``correlation_s`` time
  constant; 0 = white). Everything the robot senses is placed through its estimate, so a
  localisation error also shifts what it sees (a rigid sensor frame).
* :class:`Actuation`: commands applied ``delay_steps`` control periods late, and *slip*: the
  executed ``v`` and ``omega`` are the applied ones times ``1 + bias + noise`` (a per-run bias
  drawn once, uniform in ``[-bias, bias]``, and a per-period Gaussian noise). A 5 % omega bias at
  0.5 m/s and 1 rad/s is a 2.5 cm error of a 0.5 m turning radius; ``omega_bias_min`` keeps the
  bias's magnitude in a band (6-11 %: the paper's 3-5 cm at a 0.5 m radius).
* :class:`RangeSensing`: the detection of unknown static cells misses each cell in range with
  probability ``dropout`` per control period (so it is seen later), and places a detected cell at
  a noisy range (``range_sigma_m``); a misplaced cell enters the known map where it was *measured*
  (the true cell stays unknown to the robot). Moving obstacles are observed with Gaussian position
  and velocity noise.
* :class:`Pedestrians`: several movers that wander (``MovingObstacle.wander_seed``): speed uniform
  in 0.5-1.5 m/s, a new speed and heading after a random 1-4 s, bouncing off walls; placed near
  the path from the seed. They come beside the Section 4.4 constant-velocity mover and, by
  default, do not yield: they walk into a robot that stands in their way.
* :class:`SmallObstacles`: static discs of 4-10 cm diameter near the path that no map holds
  (Sec 4.6.2), detected only within ``detect_m`` (1 m); a contact is measured disc to disc.

:class:`Disturbances` bundles them with one ``seed``; :meth:`Disturbances.start` gives the mutable
per-run :class:`DisturbanceState` the simulator calls (:func:`core.control.simulate.simulate`).
Each model draws from its own stream (``default_rng([seed, stream])``), so adding one disturbance
does not change the random numbers of another, and the same seed gives the same run.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..grid import GridMap
from ..params import param, validate_params
from .path import TrackPath
from .robot import RobotParams, RobotState
from .world import MovingObstacle, World, WorldState

__all__ = ["PoseNoise", "Actuation", "RangeSensing", "Pedestrians", "SmallObstacles", "Disturbances",
           "DisturbanceState", "place_pedestrians", "place_small_obstacles", "STREAMS"]

STREAMS = {"pose": 1, "actuation": 2, "sensing": 3, "movers": 4, "pedestrians": 5, "small": 6}
"""Stream number of each model: model ``k`` draws from ``default_rng([seed, k])``."""



@dataclass(frozen=True)
class PoseNoise:
    """Localisation error of the pose the robot plans from (ours; the paper names "sensor inaccuracies")."""

    sigma_xy_m: float = param(
        0.0, unit="m", lo=0.0, hi=100.0,
        doc="""Stationary standard deviation [m] of the x and y errors (each).""",
        why="""noise beyond any map scale""")
    sigma_yaw_rad: float = param(
        0.0, unit="rad", lo=0.0, hi=100.0,
        doc="""Stationary standard deviation [rad] of the heading error.""",
        why="""noise far beyond a full turn""")
    correlation_s: float = param(
        1.0, unit="s", lo=0.0, hi=3600.0,
        doc="""Time constant [s] of the Gauss-Markov error (a scan-matching localiser drifts and snaps back
        over about a second); 0 = white noise, independent every control period.""",
        why="""an hour of simulated time""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        return self.sigma_xy_m > 0 or self.sigma_yaw_rad > 0


@dataclass(frozen=True)
class Actuation:
    """Actuator delay and wheel slip (ours; the paper names actuator delays and 3-5 cm turning deviations)."""

    delay_steps: int = param(
        0, unit="control periods", lo=0, hi=50,
        doc="""Commands are applied this many control periods late (0.1 s each by default).""")
    v_slip_sigma: float = param(
        0.0, lo=0.0, hi=10.0,
        doc="""Standard deviation of the per-period factor noise on the executed linear speed [fraction of
        the command].""",
        why="""ten times the commanded speed""")
    omega_slip_sigma: float = param(
        0.0, lo=0.0, hi=10.0,
        doc="""Standard deviation of the per-period factor noise on the executed angular speed [fraction].""",
        why="""as v_slip_sigma""")
    v_bias: float = param(
        0.0, lo=0.0, hi=0.9,
        doc="""Largest per-run bias [fraction] of the executed linear speed (drawn once, uniform in
        [-v_bias, v_bias]).""")
    omega_bias: float = param(
        0.0, lo=0.0, hi=0.9,
        doc="""Largest per-run bias [fraction] of the executed angular speed (a turning-radius deviation).""")
    omega_bias_min: float = param(
        0.0, lo=0.0, hi="omega_bias",
        doc="""Smallest |per-run omega bias| [fraction]: the bias is drawn with a random sign and a magnitude
        uniform in [omega_bias_min, omega_bias] (0: uniform in [-omega_bias, omega_bias]). A turn of
        radius R is then off by about R * bias / (1 + bias): 6-11 % at R = 0.5 m is the paper's 3-5 cm.""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        return bool(self.delay_steps or self.v_slip_sigma or self.omega_slip_sigma or self.v_bias or self.omega_bias)


@dataclass(frozen=True)
class RangeSensing:
    """Noise and dropouts of the range sensor (ours)."""

    dropout: float = param(
        0.0, lo=0.0, hi=0.99,
        doc="""Probability [0, 1) that a scan misses an unknown cell in range (it may be seen on a later
        scan).""")
    range_sigma_m: float = param(
        0.0, unit="m", lo=0.0, hi=100.0,
        doc="""Standard deviation [m] of the measured range to a detected unknown cell; the cell enters the
        known map where it was measured.""",
        why="""noise beyond any sensor range""")
    mover_sigma_m: float = param(
        0.0, unit="m", lo=0.0, hi=100.0,
        doc="""Standard deviation [m] of each observed mover position coordinate.""",
        why="""as range_sigma_m""")
    mover_velocity_sigma_mps: float = param(
        0.0, unit="m/s", lo=0.0, hi=100.0,
        doc="""Standard deviation [m/s] of each observed mover velocity component.""",
        why="""faster than any mover""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        return bool(self.dropout or self.range_sigma_m or self.mover_sigma_m or self.mover_velocity_sigma_mps)


@dataclass(frozen=True)
class Pedestrians:
    """Wandering pedestrians near the path (paper Sec 4.6.2: random speed 0.5-1.5 m/s and direction)."""

    count: int = param(0, lo=0, hi=20, doc="""How many.""")
    radius_m: float = param(0.3, unit="m", lo=0.0, lo_open=True, hi=100.0, doc="""Disc radius [m] of each.""",
        why="""a pedestrian larger than any roadway""")
    speed_mps: tuple[float, float] = param(
        (0.5, 1.5), unit="m/s", lo=0.0, hi=100.0, source="Sec 4.6.2",
        doc="""Range [m/s] each new speed is drawn from. Paper Sec 4.6.2.""",
        why="""faster than any pedestrian""")
    turn_s: tuple[float, float] = param(
        (1.0, 4.0), unit="s", lo=1e-9, hi=3600.0,
        doc="""Range [s] of the time between changes of speed and direction.""",
        why="""an hour of simulated time""")
    turn_rad: float = param(
        math.pi, unit="rad", lo=0.0, hi=math.pi,
        doc="""Largest heading change [rad] at a change. In [0, pi].""")
    path_fraction: tuple[float, float] = param(
        (0.15, 0.85), lo=0.0, hi=1.0,
        doc="""Range of path-length fractions near which they start. Within [0, 1].""")
    lateral_m: float = param(2.0, unit="m", lo=0.0, hi=1000.0, doc="""Largest start offset [m] from the path, either side.""",
        why="""beyond any map""")
    start_clearance_m: float = param(
        2.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Each starts at least this far [m] (centre to robot centre) from the robot's start and goal. >= 0.""",
        why="""beyond any map""")
    yields: bool = param(
        False,
        doc="""Does a pedestrian wait rather than walk into the robot? False (the default): they do not look,
        so a pedestrian can walk into a robot that stands still (a contact of class "struck",
        :data:`core.control.simulate.CONTACT_CLASSES`).""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        return self.count > 0


@dataclass(frozen=True)
class SmallObstacles:
    """Small static obstacles missing from the map (paper Sec 4.6.2: obstacles under 10 cm that grid
    maps miss), seen only at short range."""

    count: int = param(0, lo=0, hi=50, doc="""How many.""")
    radius_m: tuple[float, float] = param(
        (0.02, 0.05), unit="m", lo=0.001, hi=0.05, source="Sec 4.6.2",
        doc="""Range [m] each disc's radius is drawn from: diameters of 4-10 cm (the paper's "< 10 cm").""")
    detect_m: float = param(
        1.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Range [m], robot centre to the disc's edge, within which one is detected (a low object the
        scan plane passes over until the robot is close). Then the cells its disc overlaps enter the
        known map.""",
        why="""beyond any robot sensor""")
    path_fraction: tuple[float, float] = param(
        (0.1, 0.9), lo=0.0, hi=1.0, doc="""Range of path-length fractions near which they lie. Within [0, 1].""")
    lateral_m: float = param(
        0.3, unit="m", lo=0.0, hi=1000.0,
        doc="""Largest offset [m] from the path, either side (so the robot's disc would hit most of them).""",
        why="""beyond any map""")
    start_clearance_m: float = param(
        1.5, unit="m", lo=0.0, hi=1000.0,
        doc="""Each lies at least this far [m] (disc edge to robot centre) from the robot's start and goal.""",
        why="""beyond any map""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        return self.count > 0


@dataclass(frozen=True)
class Disturbances:
    """All disturbances of one run and the seed they draw from (all defaults: none)."""

    pose: PoseNoise = param(default_factory=PoseNoise)
    actuation: Actuation = param(default_factory=Actuation)
    sensing: RangeSensing = param(default_factory=RangeSensing)
    pedestrians: Pedestrians = param(default_factory=Pedestrians)
    small: SmallObstacles = param(default_factory=SmallObstacles)
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="""Seed of every random draw (each model on its own stream, :data:`STREAMS`).""",
        why="""a 64-bit seed""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        """True when anything is disturbed."""
        return (self.pose.active or self.actuation.active or self.sensing.active or self.pedestrians.active
                or self.small.active)

    def rng(self, stream: str) -> np.random.Generator:
        """The generator of one model (:data:`STREAMS`)."""
        return np.random.default_rng([self.seed, STREAMS[stream]])

    def start(self, dt_s: float) -> "DisturbanceState":
        """A fresh per-run state for a control period of ``dt_s``."""
        return DisturbanceState(self, dt_s)

    def with_pedestrians(self, world: World, path_m, *, robot: RobotParams = RobotParams()) -> World:
        """``world`` with :attr:`pedestrians` placed near ``path_m`` (:func:`place_pedestrians`) and the
        :attr:`small` obstacles on it (:func:`place_small_obstacles`)."""
        from dataclasses import replace

        if self.pedestrians.active:
            peds = place_pedestrians(world.true_grid, path_m, self.pedestrians, seed=self.seed, robot=robot)
            world = replace(world, movers=tuple(world.movers) + peds)
        if self.small.active:
            so = place_small_obstacles(world.true_grid, path_m, self.small, seed=self.seed, robot=robot)
            world = replace(world, small_obstacles=np.vstack([world.small_obstacles, so]),
                            small_detect_m=self.small.detect_m)
        return world


class DisturbanceState:
    """The mutable state of the disturbances during one run (the simulator owns one)."""

    def __init__(self, d: Disturbances, dt_s: float) -> None:
        self.d = d
        self.dt_s = float(dt_s)
        self._rng_pose = d.rng("pose")
        self._rng_act = d.rng("actuation")
        self._rng_sense = d.rng("sensing")
        self._rng_mov = d.rng("movers")
        p = d.pose
        # stationary start of the Gauss-Markov error
        self._err = np.array([p.sigma_xy_m, p.sigma_xy_m, p.sigma_yaw_rad]) * self._rng_pose.standard_normal(3)
        self._a = math.exp(-self.dt_s / p.correlation_s) if p.correlation_s > 0 else 0.0
        a = d.actuation
        self._queue: deque[tuple[float, float]] = deque([(0.0, 0.0)] * a.delay_steps)
        self.v_factor = 1.0 + self._rng_act.uniform(-a.v_bias, a.v_bias) if a.v_bias else 1.0
        if a.omega_bias and a.omega_bias_min:
            mag = self._rng_act.uniform(a.omega_bias_min, a.omega_bias)
            self.omega_factor = 1.0 + (mag if self._rng_act.random() < 0.5 else -mag)
        else:
            self.omega_factor = 1.0 + self._rng_act.uniform(-a.omega_bias, a.omega_bias) if a.omega_bias else 1.0
        self.last_applied = (0.0, 0.0)
        """The command ``(v, omega)`` at the wheels in the last period (after the delay, before slip)."""
        self.misplaced_cells = 0
        """Detected unknown cells that entered the known map somewhere else than their true cell."""

    # ------------------------------------------------------------------ localisation
    def estimate(self, true: RobotState) -> RobotState:
        """The pose the robot believes (true + the current error); advances the error one period.

        Velocities are the executed ones (odometry): only the pose is disturbed.
        """
        p = self.d.pose
        if not p.active:
            return true
        e = self._err
        out = RobotState(true.x_m + e[0], true.y_m + e[1], float((true.yaw_rad + e[2] + math.pi) % (2 * math.pi) - math.pi),
                         true.v_mps, true.omega_radps)
        sig = np.array([p.sigma_xy_m, p.sigma_xy_m, p.sigma_yaw_rad])
        self._err = self._a * e + math.sqrt(1.0 - self._a ** 2) * sig * self._rng_pose.standard_normal(3)
        return out

    @staticmethod
    def _to_belief(points: np.ndarray, true: RobotState, est: RobotState) -> np.ndarray:
        """Map-frame points as the robot sees them: relative to its true pose, placed through its
        estimated pose (a rigid sensor frame)."""
        if est is true:
            return points
        dth = est.yaw_rad - true.yaw_rad
        c, s = math.cos(dth), math.sin(dth)
        rel = np.asarray(points, dtype=np.float64) - true.xy
        return est.xy + rel @ np.array([[c, s], [-s, c]])

    # ------------------------------------------------------------------ moving obstacles
    def observe_movers(self, visible: np.ndarray, true: RobotState, est: RobotState) -> np.ndarray:
        """``(K, 5)`` movers as the robot observes them: through its pose estimate, with noise."""
        if not len(visible) or (est is true and not (self.d.sensing.mover_sigma_m or self.d.sensing.mover_velocity_sigma_mps)):
            return visible
        out = np.array(visible, dtype=np.float64, copy=True)
        out[:, :2] = self._to_belief(out[:, :2], true, est)
        dth = est.yaw_rad - true.yaw_rad
        if dth:
            c, s = math.cos(dth), math.sin(dth)
            out[:, 2:4] = out[:, 2:4] @ np.array([[c, s], [-s, c]])
        sg = self.d.sensing
        if sg.mover_sigma_m:
            out[:, :2] += sg.mover_sigma_m * self._rng_mov.standard_normal((len(out), 2))
        if sg.mover_velocity_sigma_mps:
            out[:, 2:4] += sg.mover_velocity_sigma_mps * self._rng_mov.standard_normal((len(out), 2))
        return out

    # ------------------------------------------------------------------ unknown static cells
    def sense(self, ws: WorldState, true: RobotState, est: RobotState, known: GridMap) -> np.ndarray:
        """The ``(n, 2)`` cells to add to the known map this period (replaces ``WorldState.sense``).

        Each unknown cell in range (of the true pose) not sensed yet is detected with probability
        ``1 - dropout``; a detected cell is measured at its centre's range plus noise and enters the
        known map at the cell under that point as placed through the pose estimate. Measurements
        that land on a known obstacle or off the map add nothing.
        """
        idx = ws.unsensed_in_range(true.xy)
        if not len(idx):
            return np.zeros((0, 2), np.int64)
        sg = self.d.sensing
        if sg.dropout > 0:
            idx = idx[self._rng_sense.random(len(idx)) >= sg.dropout]
            if not len(idx):
                return np.zeros((0, 2), np.int64)
        ws.mark_sensed(idx)
        cells = ws.world.unknown_cells[idx]
        if est is true and not sg.range_sigma_m:
            return cells
        pts = self.measure_points(known.cell_to_world(cells), true, est)
        lo = np.asarray(known.origin, dtype=np.float64)
        hi = lo + np.asarray(known.size_m)
        on = ((pts >= lo) & (pts < hi)).all(axis=1)
        meas = np.asarray(known.world_to_cell(pts[on]), dtype=np.int64).reshape(-1, 2)
        self.misplaced_cells += int((meas != cells[on]).any(axis=1).sum())
        if len(meas):
            meas = np.unique(meas, axis=0)
            meas = meas[~known.occupancy[meas[:, 1], meas[:, 0]]]
        return meas

    def measure_points(self, points: np.ndarray, true: RobotState, est: RobotState) -> np.ndarray:
        """Where the robot places map-frame ``points`` it detects: at the measured range (the true
        range plus Gaussian noise of ``range_sigma_m``, along the true bearing), through its pose
        estimate."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        sg = self.d.sensing
        if sg.range_sigma_m and len(pts):
            rel = pts - true.xy
            r = np.hypot(*rel.T)
            scale = np.where(r > 1e-9, np.maximum(r + sg.range_sigma_m * self._rng_sense.standard_normal(len(r)), 0.0)
                             / np.maximum(r, 1e-9), 1.0)
            pts = true.xy + rel * scale[:, None]
        return self._to_belief(pts, true, est)

    # ------------------------------------------------------------------ actuation
    def actuate(self, v_mps: float, omega_radps: float, robot: RobotParams) -> tuple[float, float]:
        """What the wheels execute this period for the command ``(v, omega)`` issued now."""
        a = self.d.actuation
        if not a.active:
            self.last_applied = (v_mps, omega_radps)
            return v_mps, omega_radps
        if a.delay_steps:
            self._queue.append((v_mps, omega_radps))
            v_mps, omega_radps = self._queue.popleft()
        self.last_applied = (v_mps, omega_radps)
        fv, fw = self.v_factor, self.omega_factor
        if a.v_slip_sigma:
            fv += a.v_slip_sigma * float(self._rng_act.standard_normal())
        if a.omega_slip_sigma:
            fw += a.omega_slip_sigma * float(self._rng_act.standard_normal())
        v = min(max(v_mps * max(fv, 0.0), 0.0), robot.v_max_mps * 1.5)
        w = omega_radps * max(fw, 0.0)
        return float(v), float(w)


def place_pedestrians(true_grid: GridMap, path_m, params: Pedestrians, *, seed: int,
                      robot: RobotParams = RobotParams()) -> tuple[MovingObstacle, ...]:
    """``params.count`` wandering movers near ``path_m``, placed from ``seed`` (deterministic).

    Each starts at a random path fraction, offset sideways by up to ``lateral_m``, on free ground
    (clearance >= its radius + 0.1 m on ``true_grid``), ``start_clearance_m`` from the path's ends
    and clear of the others; its wander seed comes from ``seed``. Fewer are returned when the map
    has no room (each gets 200 tries).
    """
    from ..clearance.field import clearance_field

    if not params.active:
        return ()
    path = TrackPath.from_points(path_m)
    rng = np.random.default_rng([int(seed), STREAMS["pedestrians"]])
    field_ = clearance_field(true_grid)
    start, goal = path.points_m[0], path.goal_m
    L = path.length_m
    out: list[MovingObstacle] = []
    placed: list[np.ndarray] = []
    for _k in range(params.count):
        for _ in range(200):
            s = rng.uniform(*params.path_fraction) * L
            c = path.point_at(s)
            h = 0.25
            d = path.point_at(min(s + h, L)) - path.point_at(max(s - h, 0.0))
            n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9)
            p = c + rng.uniform(-params.lateral_m, params.lateral_m) * n
            heading = rng.uniform(-math.pi, math.pi)
            wseed = int(rng.integers(0, 2**31 - 1))
            if float(field_.at(p)) < params.radius_m + 0.1:
                continue
            need = params.start_clearance_m + params.radius_m + robot.radius_m
            if min(np.hypot(*(p - start)), np.hypot(*(p - goal))) < need:
                continue
            if any(np.hypot(*(p - q)) < 2 * params.radius_m + 0.3 for q in placed):
                continue
            out.append(MovingObstacle(position_m=(float(p[0]), float(p[1])),
                                      velocity_mps=(math.cos(heading), math.sin(heading)),
                                      radius_m=params.radius_m, wander_seed=wseed, wander_speed_mps=params.speed_mps,
                                      wander_turn_s=params.turn_s, wander_turn_rad=params.turn_rad,
                                      yields=bool(params.yields)))
            placed.append(p)
            break
    return tuple(out)


def place_small_obstacles(true_grid: GridMap, path_m, params: SmallObstacles, *, seed: int,
                          robot: RobotParams = RobotParams()) -> np.ndarray:
    """``(M, 3)`` ``[x, y, radius]`` small obstacles near ``path_m``, placed from ``seed`` (deterministic).

    Each lies at a random path fraction, offset sideways by up to ``lateral_m``, on free ground
    (the disc clear of every obstacle square of ``true_grid``), ``start_clearance_m`` from the
    robot at the path's ends and not on another. Fewer are returned when there is no room (200
    tries each).
    """
    from ..clearance.field import clearance_field

    if not params.active:
        return np.zeros((0, 3))
    path = TrackPath.from_points(path_m)
    rng = np.random.default_rng([int(seed), STREAMS["small"]])
    field_ = clearance_field(true_grid)
    start, goal = path.points_m[0], path.goal_m
    L = path.length_m
    out: list[tuple[float, float, float]] = []
    for _k in range(params.count):
        for _ in range(200):
            s = rng.uniform(*params.path_fraction) * L
            c = path.point_at(s)
            h = 0.25
            d = path.point_at(min(s + h, L)) - path.point_at(max(s - h, 0.0))
            n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9)
            p = c + rng.uniform(-params.lateral_m, params.lateral_m) * n
            r = float(rng.uniform(*params.radius_m))
            if float(field_.at(p)) < r + 0.01:
                continue
            need = params.start_clearance_m + r + robot.radius_m
            if min(np.hypot(*(p - start)), np.hypot(*(p - goal))) < need:
                continue
            if any(np.hypot(p[0] - q[0], p[1] - q[1]) < r + q[2] + 0.05 for q in out):
                continue
            out.append((float(p[0]), float(p[1]), r))
            break
    return np.array(out, dtype=np.float64).reshape(-1, 3)
