"""Robustness sweep: DWA tracking under the disturbances of paper Sec 4.6, over conditions x seeds x maps.

A run is one map, one seed and one **condition** (a :class:`~core.control.disturbances.Disturbances`
without its seed, :data:`CONDITIONS`), tracked by one or more **variants** (:data:`VARIANTS`):
``baseline`` is the paper's DWA (no safety filter, no strategy), each strategy of Sec 4.6 (and
ours) alone on top of it, and ``all`` with every strategy on. Per map and seed, everything but the
condition and variant is shared, so conditions and variants are compared on the same worlds:

* the **map**: ``tunnel`` is the roadway generator ``tunnel:SEED`` (a map whose start and goal
  cannot be joined for the robot's footprint is redrawn as ``tunnel:SEED+1000k``); ``depot``
  (a 5 cm SLAM map), ``warehouse`` and ``tb3_sandbox`` are the Nav2 maps in
  ``shared/benchmarks/ros_maps`` (tb3_sandbox is also bundled, so it runs without the shared
  folder; a missing map is skipped with a note); any map **file** the loaders read is a map too,
  with its own start and goal or one drawn from the seed (:func:`nav2_start_goal`);
* the **plan** (the full pipeline: adaptive A* + Q-learning + B-spline, on the map inflated by
  radius + the robot's margin, :data:`PLAN_MARGIN_M`; re-plans likewise) and the **Sec 4.4 scenario** (one unknown static obstacle on the path, one
  constant-velocity mover across it, timed by a nominal dry run with the paper's DWA);
* the condition's random draws come from the run seed (each model on its own stream), its
  pedestrians and small obstacles are placed from it.

The **robot** is the default disc (radius 0.4 m, margin :data:`PLAN_MARGIN_M`) unless a task
names one (:attr:`RobustTask.robot`, ``--robot-radius``/``--robot-length``/``--robot-width``/
``--robot-offset``/``--set robot.*``): its footprint is planned (a rectangle by the heading-aware
lattice), re-planned and collided with (the oriented polygon), its margin is the plans' margin, and
every record names it (``footprint``).

A variant's safety filter and strategies are told the bounds of the condition it runs in (a
robot's datasheet: its latency, slip, localisation and range errors, the range at which it sees
small obstacles; :func:`core.control.safety_filter.bounds_for`).

Each task (map, seed, condition) yields one flat record per variant; a record depends only on the
task, so serial, pool and Dask sweeps give the same records (``*time_s`` fields aside). A
:class:`RobustTask` names its runner, :func:`run_robust_task` (:attr:`RobustTask.runner`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..control.strategies import SPEED_CHANGE_WEIGHT as _SPEED_CHANGE_WEIGHT
from .sweep import Record

__all__ = ["Condition", "CONDITIONS", "Variant", "VARIANTS", "DWA_VARIANTS", "DEFAULT_VARIANTS", "MAPS", "RobustTask",
           "build_robust_tasks", "run_robust_task", "nav2_start_goal", "resolve_map", "condition_disturbances",
           "available_maps", "ROS_MAPS_DIR", "DEFAULT_MAPS", "world_for", "run_condition", "dwa_params",
           "variant_advice", "OSC_THRESHOLDS", "map_label", "DEFAULT_SEEDS"]

def _shared_ros_maps(package_root: Path) -> Path | None:
    """``../shared/benchmarks/ros_maps`` beside a checkout whose root is ``package_root``; None
    when ``package_root`` is not a checkout (an installed package sits in ``site-packages``,
    beside which there is nothing of ours)."""
    if (package_root / "pyproject.toml").is_file() and (package_root / "core").is_dir():
        return package_root.parent / "shared" / "benchmarks" / "ros_maps"
    return None


ROS_MAPS_DIR: Path | None = _shared_ros_maps(Path(__file__).resolve().parents[2])
"""Where the Nav2 maps are looked for when running from a clone (``../shared/benchmarks/ros_maps``
beside the checkout); None for an installed package, which reads its bundled copies."""

MAPS = ("tunnel", "tb3_sandbox", "depot", "warehouse")
"""Map names a sweep accepts (besides map files)."""
DEFAULT_MAPS = ("tunnel", "depot")
"""The default maps: the generated roadway and a 5 cm SLAM map. tb3_sandbox (a TurtleBot world) has no room for the 0.4 m robot: its largest
region with 0.55 m clearance spans 1.4 m, so its runs are 1 m long (ask for it to see); warehouse
(1674 x 1006 cells at 3 cm) is slow to plan on: ask for it."""
PLAN_MARGIN_M = 0.1
"""Margin [m] beyond the robot radius the sweep's plans and re-plans inflate by (the robot's own
``RobotParams.margin_m``; a tighter plan leaves a robot that must keep a margin for its own pose
error no room), and the clearance the Sec 4.4 obstacle's detour keeps beyond the radius."""
TUNNEL_REDRAWS = 5
"""A tunnel map without a footprint path is redrawn this many times (seed + 1000 k)."""


@dataclass(frozen=True)
class Condition:
    """A named set of disturbances (the seed is the run's)."""

    name: str
    description: str
    disturbances: Any
    """A :class:`~core.control.disturbances.Disturbances` (its seed is replaced by the run seed)."""


def _conditions() -> dict[str, Condition]:
    from ..control.disturbances import (Actuation, Disturbances, Pedestrians, PoseNoise, RangeSensing,
                                        SmallObstacles)

    pose = PoseNoise(sigma_xy_m=0.05, sigma_yaw_rad=0.02, correlation_s=1.0)
    act_delay = Actuation(delay_steps=2)
    act_slip = Actuation(v_slip_sigma=0.1, omega_slip_sigma=0.1, v_bias=0.05, omega_bias=0.1)
    act_turn = Actuation(omega_bias=0.11, omega_bias_min=0.06)
    sensing = RangeSensing(dropout=0.5, range_sigma_m=0.02, mover_sigma_m=0.05, mover_velocity_sigma_mps=0.1)
    peds = Pedestrians(count=4)
    small = SmallObstacles(count=3)
    c = [
        Condition("nominal", "no disturbance (the paper's Sec 4.4 set-up)", Disturbances()),
        Condition("pose", "localisation error: 5 cm and 0.02 rad (1.1 deg) standard deviation, 1 s correlation",
                  Disturbances(pose=pose)),
        Condition("sensing", "LiDAR range noise 2 cm (Sec 4.6.1's +-2 cm as one standard deviation), unknown cells "
                             "missed with probability 0.5 per scan; movers seen with 5 cm / 0.1 m/s noise",
                  Disturbances(sensing=sensing)),
        Condition("turning", "turning deviation: omega off by a per-run bias of 6-11 % (3-5 cm at a 0.5 m turn "
                             "radius, Sec 4.6.1)", Disturbances(actuation=act_turn)),
        Condition("delay", "commands applied 2 control periods (0.2 s) late", Disturbances(actuation=act_delay)),
        Condition("slip", "executed v and omega off by a per-run bias (up to 5 % and 10 %) and 10 % noise per period",
                  Disturbances(actuation=act_slip)),
        Condition("pedestrians", "4 pedestrians near the path that do not yield: 0.5-1.5 m/s, new speed and heading "
                                 "every 1-4 s (Sec 4.6.2)", Disturbances(pedestrians=peds)),
        Condition("small", "3 obstacles of 4-10 cm missing from the map near the path, seen only within 1 m "
                           "(Sec 4.6.2)", Disturbances(small=small)),
        Condition("combined", "all of the above at once (slip with the turning band, delay 0.2 s)",
                  Disturbances(pose=pose, actuation=dataclasses.replace(act_slip, delay_steps=2, omega_bias=0.11,
                                                                        omega_bias_min=0.06),
                               sensing=sensing, pedestrians=peds, small=small)),
    ]
    return {x.name: x for x in c}


CONDITIONS: dict[str, Condition] = _conditions()
"""The built-in conditions by name."""

@dataclass(frozen=True)
class Variant:
    """A DWA variant: DwaParams overrides and re-plan advice (``"known"``: from the condition)."""

    name: str
    description: str
    dwa: dict
    """DwaParams field overrides; ``latency_steps: "known"`` is the condition's actuation delay."""
    advice: dict = dataclasses.field(default_factory=dict)
    """:class:`~core.control.strategies.ReplanAdvice` field overrides."""
    ekf: bool = False
    """Replace the localiser by the EKF (:mod:`core.control.estimation`)."""


def _variants() -> dict[str, Variant]:
    off = {"safety_filter": False}
    every = {"safety_filter": True, "latency_steps": "known", "w_speed_change": SPEED_CHANGE_WEIGHT}
    v = [
        Variant("baseline", "the paper's DWA: no safety filter, no strategy", dict(off)),
        Variant("latency", "compensates the known actuation delay (DwaParams.latency_steps: decides from the pose "
                           "predicted after the commands still on their way)", dict(off, latency_steps="known")),
        Variant("filter", "the safety filter (worst-case backup manoeuvre, core.control.safety_filter), with the "
                          "delay compensation it needs to know where the robot will be",
                {"safety_filter": True, "latency_steps": "known"}),
        Variant("speed_penalty", f"a speed-change penalty in the DWA cost: turn-direction reversals cost (Sec 4.6.2's "
                                 f"robust-RL idea; DwaParams.w_speed_change = {SPEED_CHANGE_WEIGHT:g})",
                dict(off, w_speed_change=SPEED_CHANGE_WEIGHT)),
        Variant("beta", "re-plans weigh the heading cost by beta, the measured turning deviation (Sec 4.6.1)",
                dict(off), {"beta": True}),
        Variant("heuristic", "re-plans lower the stage weight to 1 + 0.2 r/R at low sensor confidence (Sec 4.6.1)",
                dict(off), {"low_confidence": True}),
        Variant("ekf", "an EKF fuses wheel odometry, LiDAR scans against the known map and the localiser (a "
                       "noisier second sensor, Sec 4.6.1's vision) into the pose", dict(off), ekf=True),
        Variant("all", "every strategy above at once; the safety filter's pose bound comes from the EKF's covariance",
                dict(every), {"beta": True, "low_confidence": True}, ekf=True),
    ]
    out = {x.name: x for x in v}
    out["improved"] = dataclasses.replace(out["all"], name="improved",
                                          description="the name the studio used before: the same as all")
    return out


SPEED_CHANGE_WEIGHT = _SPEED_CHANGE_WEIGHT
"""Weight of the speed-change penalty in the speed_penalty and all variants (ours; the paper gives
none; :data:`core.control.strategies.SPEED_CHANGE_WEIGHT`, which the front door's default uses too)."""

VARIANTS: dict[str, Variant] = _variants()
"""The variants by name (``improved`` is an alias of ``all``)."""

DWA_VARIANTS = VARIANTS
"""The same dict under its earlier name."""

DEFAULT_VARIANTS = ("baseline", "all")
"""The variants a sweep runs unless told (``--variants`` picks any of :data:`VARIANTS`)."""

OSC_THRESHOLDS = (0.3, 0.5, 0.7)
"""The oscillation detector's turn-rate thresholds [rad/s] the sweep measures at (its default is the first)."""

DEFAULT_SEEDS = 50
"""Seeds 1..50 unless told (``--seeds``)."""


def condition_disturbances(name: str, seed: int):
    """The :class:`Disturbances` of condition ``name`` for run ``seed``."""
    if name not in CONDITIONS:
        raise ValueError(f"unknown condition {name!r}; choose from {', '.join(CONDITIONS)}")
    return dataclasses.replace(CONDITIONS[name].disturbances, seed=int(seed))


@dataclass(frozen=True)
class RobustTask:
    """One map, seed and condition, and the DWA variants to track it with. Picklable; its records
    depend only on it."""

    map: str
    """A name of :data:`MAPS` or the path of a map file (:func:`core.io.load_map` reads it)."""
    seed: int
    """Run seed (tunnel map seed, Nav2 start/goal, scenario and disturbances). >= 0."""
    condition: str
    """A name of :data:`CONDITIONS`."""
    variants: tuple[str, ...] = DEFAULT_VARIANTS
    """Variants (:data:`VARIANTS`)."""
    use_pipeline: bool = True
    """Plan with the full pipeline (else adaptive A* only, faster)."""
    experiment: str = "robustness"
    """The experiment's name (the records' ``experiment`` field)."""
    robot: Any = None
    """The :class:`~core.robot.RobotParams` tracked (None: the default disc, the plans' margin
    :data:`PLAN_MARGIN_M`); a given robot's own ``margin_m`` is the plans' margin."""
    warm: tuple[str, ...] = ("tracking",)
    """The :func:`core.warmup.warmup` parts a run needs compiled (:attr:`Task.warm`)."""

    @property
    def runner(self):
        """The task's runner: :func:`run_robust_task`."""
        return run_robust_task

    def __post_init__(self) -> None:
        if self.map not in MAPS and not Path(self.map).is_file():
            raise ValueError(f"unknown map {self.map!r}: not one of {', '.join(MAPS)} and not a map file")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        if self.condition not in CONDITIONS:
            raise ValueError(f"unknown condition {self.condition!r}; choose from {', '.join(CONDITIONS)}")
        v = tuple(str(x) for x in self.variants)
        bad = [x for x in v if x not in VARIANTS]
        if bad or not v:
            raise ValueError(f"unknown DWA variant(s) {', '.join(bad) or '(none)'}; choose from {', '.join(VARIANTS)}")
        object.__setattr__(self, "variants", v)
        from ..robot import RobotParams

        if self.robot is not None and not isinstance(self.robot, RobotParams):
            raise ValueError(f"robot must be a RobotParams (or None for the default disc), got {type(self.robot).__name__}")


def available_maps(names: Sequence[str] = DEFAULT_MAPS) -> tuple[tuple[str, ...], list[str]]:
    """``(usable, notes)``: the maps of ``names`` that can be loaded here, and why others cannot."""
    from ..assets import asset_path

    usable, notes = [], []
    for n in names:
        if n == "tunnel" or (n not in MAPS and Path(n).is_file()):
            usable.append(n)
            continue
        if n not in MAPS:
            notes.append(f"{n}: not a map name ({', '.join(MAPS)}) nor a map file; skipped")
            continue
        if ROS_MAPS_DIR is not None and (ROS_MAPS_DIR / f"{n}.yaml").is_file():
            usable.append(n)
            continue
        try:
            asset_path(f"presets/{n}.yaml")
        except (FileNotFoundError, ValueError, LookupError):
            where = f"in {ROS_MAPS_DIR} nor bundled" if ROS_MAPS_DIR is not None else "among the bundled maps"
            notes.append(f"{n}: not found {where}; skipped")
        else:
            usable.append(n)
            if ROS_MAPS_DIR is not None:  # a clone without the shared benchmarks beside it: say which copy
                notes.append(f"{n}: {ROS_MAPS_DIR / f'{n}.yaml'} not found; using the bundled copy")
    return tuple(usable), notes


def build_robust_tasks(*, seeds: Sequence[int], conditions: Sequence[str] | None = None,
                       maps: Sequence[str] = DEFAULT_MAPS, variants: Sequence[str] = DEFAULT_VARIANTS,
                       use_pipeline: bool = True, robot: Any = None) -> list[RobustTask]:
    """Tasks in map -> seed -> condition order (so a chunk of consecutive tasks shares plans);
    ``robot`` (a :class:`~core.robot.RobotParams`, None: the default disc) for every task."""
    conds = tuple(conditions) if conditions else tuple(CONDITIONS)
    return [RobustTask(m, int(s), c, tuple(variants), use_pipeline, robot=robot) for m in maps for s in seeds
            for c in conds]


def _robot(robot: Any):
    """``(RobotParams, plan margin [m])`` of a task's robot (None: the default disc and :data:`PLAN_MARGIN_M`)."""
    from ..robot import RobotParams

    if robot is None:
        return RobotParams(), PLAN_MARGIN_M
    return robot, float(robot.margin_m)


def _rect_endpoints(grid, robot, seed: int):
    """Start and goal for a rectangular footprint on a map without its own: drawn from ``seed`` as
    :func:`nav2_start_goal` draws them, with room to turn in place (the circumscribed radius +
    margin), else the ends of a long route where it can turn (:func:`core.safety.oriented.footprint_endpoints`)."""
    try:
        return nav2_start_goal(grid, seed, clearance_m=robot.circumscribed_radius_m + robot.margin_m + 0.05)
    except ValueError:
        from ..safety.oriented import footprint_endpoints

        return footprint_endpoints(grid, robot=robot)


# ------------------------------------------------------------------------------ maps and plans
_GRIDS: dict[str, Any] = {}


def _nav2_grid(name: str):
    if name not in _GRIDS:
        import warnings

        from ..assets import asset_path
        from ..io import load_map

        if name in MAPS:
            p = ROS_MAPS_DIR / f"{name}.yaml" if ROS_MAPS_DIR is not None else None
        else:
            p = Path(name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SLAM grey read as free: said once by the loader, not per process
            _GRIDS[name] = load_map(p if p is not None and p.is_file() else asset_path(f"presets/{name}.yaml"))
    return _GRIDS[name]


def map_label(name: str) -> str:
    """How a map is named in reports: its name, or a map file's stem."""
    return name if name in MAPS else Path(name).stem


def nav2_start_goal(grid, seed: int, *, clearance_m: float = 0.55, min_m: float = 6.0, max_m: float = 15.0):
    """Start and goal cells for a map without its own, drawn from ``seed``.

    Both have centre clearance >= ``clearance_m`` (radius + margin + 0.1 m) and lie in the largest
    8-connected region of such cells; the goal is ``min_m``-``max_m`` metres (straight line) from
    the start (the widest range that exists when none is). Deterministic.
    """
    from scipy import ndimage

    from ..clearance.field import clearance_field

    ok = ~clearance_field(grid).centre_closer_than(clearance_m)
    lab, n = ndimage.label(ok, structure=np.ones((3, 3)))
    if n == 0:
        raise ValueError(f"{grid.name}: no cell has {clearance_m} m clearance for a start")
    sizes = np.bincount(lab.ravel())[1:]
    cells = np.argwhere(lab == 1 + int(np.argmax(sizes)))[:, ::-1]  # (x, y)
    rng = np.random.default_rng([int(seed), 4242])
    xy = grid.cell_to_grid_m(cells)
    for _ in range(50):
        s = cells[rng.integers(len(cells))]
        d = np.hypot(*(xy - grid.cell_to_grid_m(s)).T)
        cand = np.flatnonzero((d >= min_m) & (d <= max_m))
        if len(cand):
            g = cells[cand[rng.integers(len(cand))]]
            return (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
    s = cells[rng.integers(len(cells))]
    d = np.hypot(*(xy - grid.cell_to_grid_m(s)).T)
    g = cells[int(np.argmax(d))]
    return (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))


_PLANS: "OrderedDict[tuple, Any]" = OrderedDict()


def resolve_map(name: str, seed: int, *, use_pipeline: bool = True, robot: Any = None):
    """``(spec, grid, start, goal, plan)`` for a map name and seed (cached per process), planned for
    ``robot`` (None: the default disc). A rectangle on a tunnel whose own ends do not hold it is
    planned between the ends of a long route where it can turn in place, before the map is redrawn."""
    from ..control.scenario import plan_for_tracking

    rb, margin = _robot(robot)
    key = (name, int(seed), bool(use_pipeline), robot)
    if key in _PLANS:
        _PLANS.move_to_end(key)
        return _PLANS[key]
    if name == "tunnel":
        from ..io import load_map

        for k in range(TUNNEL_REDRAWS + 1):
            spec = f"tunnel:{int(seed) + 1000 * k}"
            grid = load_map(spec)
            start, goal = tuple(grid.meta["start"]), tuple(grid.meta["goal"])
            pp = _plan_quiet(plan_for_tracking, grid, start, goal, use_pipeline=use_pipeline, margin_m=margin, robot=rb)
            if not pp.success and rb.footprint is not None:
                from ..errors import PlanningError
                from ..safety.oriented import footprint_endpoints

                try:
                    start, goal = footprint_endpoints(grid, robot=rb)
                except PlanningError:
                    continue
                pp = _plan_quiet(plan_for_tracking, grid, start, goal, use_pipeline=use_pipeline, margin_m=margin,
                                 robot=rb)
            if pp.success:
                break
    else:
        grid = _nav2_grid(name)
        spec = name
        meta = getattr(grid, "meta", {}) or {}
        if name not in MAPS and meta.get("start") is not None and meta.get("goal") is not None:
            start, goal = tuple(meta["start"]), tuple(meta["goal"])
        elif rb.footprint is not None:
            start, goal = _rect_endpoints(grid, rb, seed)
        else:
            start, goal = nav2_start_goal(grid, seed)
        pp = _plan_quiet(plan_for_tracking, grid, start, goal, use_pipeline=use_pipeline, margin_m=margin, robot=rb)
    out = (spec, grid, start, goal, pp)
    _PLANS[key] = out
    while len(_PLANS) > 6:
        _PLANS.popitem(last=False)
    return out


def _plan_quiet(plan_for_tracking, grid, start, goal, **kw):
    """``plan_for_tracking``, a start or goal the footprint does not fit a failed plan (its reason)
    rather than an error: the sweep records it as a run without a plan."""
    from ..control.scenario import PlannedPath
    from ..errors import PlanningError

    try:
        return plan_for_tracking(grid, start, goal, **kw)
    except PlanningError as exc:
        if kw.get("robot") is None or kw["robot"].footprint is None:
            raise
        return PlannedPath(False, np.zeros((0, 2)), "", str(exc), {})


_SCENARIOS: "OrderedDict[tuple, Any]" = OrderedDict()


def world_for(name: str, seed: int, *, use_pipeline: bool = True, robot: Any = None):
    """``(spec, grid, plan, scenario)``: the Sec 4.4 scenario of this map and seed for ``robot``
    (None: the default disc), timed by a nominal dry run with the paper's DWA (cached per process);
    scenario None without a plan."""
    from ..control.dwa import DwaParams
    from ..control.scenario import ScenarioParams, make_replanner, timed_scenario
    from ..control.simulate import SimParams

    rb, margin = _robot(robot)
    key = (name, int(seed), bool(use_pipeline), robot)
    if key in _SCENARIOS:
        _SCENARIOS.move_to_end(key)
        return _SCENARIOS[key]
    spec, grid, start, goal, pp = resolve_map(name, seed, use_pipeline=use_pipeline, robot=robot)
    sc = None
    if pp.success:
        sc = timed_scenario(grid, pp.path_m, seed=int(seed), sim=SimParams(record_fan=False),
                            dwa=DwaParams(safety_filter=False), robot=rb, planner=make_replanner(robot=rb, margin_m=margin),
                            scenario=ScenarioParams(detour_clearance_m=rb.inscribed_radius_m + margin))
    out = (spec, grid, pp, sc)
    _SCENARIOS[key] = out
    while len(_SCENARIOS) > 6:
        _SCENARIOS.popitem(last=False)
    return out


def dwa_params(variant: str, condition: str = "nominal", overrides: dict | None = None, *,
               resolution_m: float | None = None):
    """The :class:`DwaParams` of a variant on a robot with ``condition``'s disturbances: its
    overrides, the latency ``"known"`` from the condition's actuation, and the safety filter's
    bounds from the condition (:func:`~core.control.safety_filter.bounds_for`; ``resolution_m``
    is the map's cell size, None: 5 cm, the finest map of the sweep, which is the widest bound)."""
    from ..control.dwa import DwaParams
    from ..control.safety_filter import bounds_for

    if variant not in VARIANTS:
        raise ValueError(f"unknown DWA variant {variant!r}; choose from {', '.join(VARIANTS)}")
    over = dict(VARIANTS[variant].dwa, **(overrides or {}))
    dist = CONDITIONS[condition].disturbances
    if over.get("latency_steps") == "known":
        over["latency_steps"] = dist.actuation.delay_steps
    p = dataclasses.replace(DwaParams(), **over)
    return p.with_filter(bounds_for(dist, resolution_m=0.05 if resolution_m is None else float(resolution_m),
                                    base=p.filter))


def variant_advice(variant: str):
    """The :class:`~core.control.strategies.ReplanAdvice` of a variant."""
    from ..control.strategies import ReplanAdvice

    if variant not in VARIANTS:
        raise ValueError(f"unknown DWA variant {variant!r}; choose from {', '.join(VARIANTS)}")
    return ReplanAdvice(**VARIANTS[variant].advice)


def run_condition(grid, scenario, *, condition: str, seed: int, variant: str = "baseline", record_fan: bool = False,
                  dwa_overrides: dict | None = None, robot: Any = None, ekf_params: Any = None):
    """Track ``scenario`` under ``condition`` (run ``seed``) with ``variant`` and ``robot`` (None:
    the default disc): ``(TrackResult, world)`` (the world with the condition's pedestrians and
    small obstacles). The EKF variants' filter is told the condition's slip and localiser bounds
    (:func:`~core.control.estimation.ekf_for`) unless ``ekf_params`` (an
    :class:`~core.control.estimation.EkfParams`) is given."""
    from ..control.tracking_run import simulate_disturbed

    from ..control.estimation import ekf_for

    rb, margin = _robot(robot)
    dist = condition_disturbances(condition, seed)
    return simulate_disturbed(grid, scenario, disturbances=dist,
                              dwa=dwa_params(variant, condition, dwa_overrides, resolution_m=grid.resolution),
                              record_fan=record_fan, advice=variant_advice(variant), robot=rb,
                              estimator=(ekf_params if ekf_params is not None else ekf_for(dist)) if VARIANTS[variant].ekf else None, replan_margin_m=margin)


def _f(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def run_robust_task(task: RobustTask) -> list[Record]:
    """The records of one task: one per variant."""
    from ..control.tracking_metrics import OscillationParams, measure_run, omega_reversals

    t0 = time.perf_counter()
    spec, grid, pp, sc = world_for(task.map, task.seed, use_pipeline=task.use_pipeline, robot=task.robot)
    setup = time.perf_counter() - t0
    rb, margin = _robot(task.robot)
    base: Record = {"experiment": "robustness", "map": map_label(task.map), "map_spec": spec, "seed": task.seed,
                    "condition": task.condition, "footprint": rb.describe_footprint(), "robot_margin_m": margin, "planned": bool(pp.success), "plan_source": pp.source,
                    "path_length_m": _f(float(np.hypot(*np.diff(pp.path_m, axis=0).T).sum())) if pp.success else None}
    out = []
    done: dict[Any, Record] = {}  # (DwaParams, advice) -> record: variants that are the same here run once
    for v in task.variants:
        rec = dict(base, variant=v)
        params = dwa_params(v, task.condition, resolution_m=grid.resolution)
        key = (params, variant_advice(v), VARIANTS[v].ekf)
        if sc is not None and key in done:
            out.append(dict(done[key], variant=v))
            continue
        if sc is None:
            rec.update(success=False, reason=f"no plan: {pp.reason}", collisions=0, at_fault=0)
            out.append(rec)
            continue
        t1 = time.perf_counter()
        res, world = run_condition(grid, sc, condition=task.condition, seed=task.seed, variant=v, robot=task.robot)
        m = res.metrics
        meas = measure_run(res)
        traj = res.trajectory
        dist = float(m.distance_m)
        rec.update(
            success=bool(m.success), reason=m.reason, collisions=int(m.collisions), at_fault=int(m.collisions),
            contacts_static=int(m.contacts_static), contacts_mover=int(m.contacts_mover),
            struck_while_stopped=int(m.struck),
            struck_standing=sum(c.kind == "struck" and abs(c.robot_v_mps) <= 1e-6 for c in res.contacts),
            struck_braking=sum(c.kind == "struck" and abs(c.robot_v_mps) > 1e-6 for c in res.contacts),
            filter_stops=int(res.filter_stops),
            min_clearance_m=_f(min(m.min_clearance_static_m, m.min_clearance_moving_m)),
            min_clearance_static_m=_f(m.min_clearance_static_m), min_clearance_moving_m=_f(m.min_clearance_moving_m),
            time_to_goal_s=_f(m.time_to_goal_s), sim_duration_s=_f(m.duration_s), distance_m=_f(m.distance_m),
            path_error_mean_m=_f(meas.path_error_mean_m), path_error_p95_m=_f(meas.path_error_p95_m),
            path_error_max_m=_f(meas.path_error_max_m), oscillation=_f(meas.oscillation),
            reversals=meas.reversals, oscillating=meas.oscillating, replans=int(m.replans),
            stuck_events=int(m.stuck_events), recovered_events=int(m.recovered_events),
            sensed_cells=int(m.sensed_cells), misplaced_cells=int(res.misplaced_cells),
            pedestrians=sum(mv.mode == "wander" for mv in world.movers),
            small_obstacles=int(len(world.small_obstacles)), steps=int(m.steps),
            beta=_f(float(res.beta)), turn_deviation_m=_f(float(res.turn_deviation_m)),
            low_confidence=bool(res.low_confidence),
            estimate_error_mean_m=_f(res.estimate_error_mean_m), estimate_error_max_m=_f(res.estimate_error_max_m),
            bound_exceeded_steps=int(res.bound_exceeded_steps),
            dwa_step_median_time_s=_f(m.dwa_step_ms_median / 1e3),
            run_time_s=time.perf_counter() - t1 + setup / len(task.variants),
        )
        op = OscillationParams()
        for th in OSC_THRESHOLDS:
            rev = omega_reversals(traj[:, 0], traj[:, 5], th)
            k = op.episode_reversals
            episode = bool(len(rev) >= k and ((rev[k - 1:] - rev[: len(rev) - k + 1]) <= op.episode_window_s + 1e-9).any())
            rec[f"reversals_{th:g}"] = int(len(rev))
            rec[f"oscillation_{th:g}"] = _f(len(rev) / dist) if dist > 1e-9 else 0.0
            rec[f"oscillating_{th:g}"] = episode
        done[key] = rec
        out.append(rec)
    return out
