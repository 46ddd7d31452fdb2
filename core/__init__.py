"""spraypath core: grid maps and the planning pipeline, headless (numpy, scipy, numba; no viser).

Public names are re-exported here; the code lives in one module per concern.
"""

# First: numba's cache folder keyed by a hash of the sources, before any kernel is decorated.
from . import _numba_cache as _numba_cache

from .grid import GridMap as GridMap
from .grid import as_cell as as_cell
from .results import PlanMetrics as PlanMetrics
from .results import PlanResult as PlanResult
from .results import SearchTrace as SearchTrace
from .results import path_metrics as path_metrics

# --- maps: readers, writers, generators (core.io) ---
from .generators import TunnelParams as TunnelParams
from .generators import paper_start_goal as paper_start_goal
from .generators import random_map as random_map
from .generators import tunnel_map as tunnel_map
from .io import MapFormatError as MapFormatError
from .io import load_map as load_map
from .io import save_map as save_map

# --- the front door (core.api): one Problem; plan / track / spray, robot-safe by default ---
from .api import PlanReport as PlanReport
from .api import Problem as Problem
from .api import ScanReport as ScanReport
from .api import SprayReport as SprayReport
from .api import TrackReport as TrackReport
from .api import plan as plan
from .api import spray as spray
from .api import spray_scan as spray_scan
from .api import track as track

# --- planners (core.planners): the grid searches themselves; core.planners.plan is the raw search ---
from .planners import PLANNERS as PLANNERS
from .planners import AdaptiveAStarParams as AdaptiveAStarParams
from .planners import AStarParams as AStarParams
from .planners import plan_adaptive_astar as plan_adaptive_astar
from .planners import plan_fixed as plan_fixed
from .planners import plan_traditional_astar as plan_traditional_astar

# --- safety: unsafe segments, Q-learning, B-spline, pipeline (core.safety) ---
from .safety import BSplineParams as BSplineParams
from .safety import PipelineParams as PipelineParams
from .safety.profile import SafetyParams as SafetyParams
from .safety import PipelineResult as PipelineResult
from .safety import QLearningParams as QLearningParams
from .safety import RepairResult as RepairResult
from .safety import SegmentRepair as SegmentRepair
from .safety import SmoothResult as SmoothResult
from .safety import UnsafeSegment as UnsafeSegment
from .safety import find_unsafe_segments as find_unsafe_segments
from .safety import repair_path as repair_path
from .safety import replan_segment as replan_segment
from .safety import run_pipeline as run_pipeline
from .safety import smooth_bspline as smooth_bspline

# --- control: robot, DWA, world simulation (core.control) ---
from .control import DwaParams as DwaParams
from .control import MovingObstacle as MovingObstacle
from .control import RobotParams as RobotParams
from .control import RobotState as RobotState
from .control import ScenarioParams as ScenarioParams
from .control import SimParams as SimParams
from .control import TrackResult as TrackResult
from .control import World as World
from .control import dwa_step as dwa_step
from .control import paper_scenario as paper_scenario
from .control import run_tracking as run_tracking
from .control import simulate as simulate

# --- experiments (core.experiments) ---
from .experiments import build_tasks as build_tasks
from .experiments import run_sweep as run_sweep
from .experiments import write_report as write_report

# --- export: path and metrics files (core.export) ---
from .export import metrics_to_json as metrics_to_json
from .export import path_to_csv as path_to_csv
from .export import path_to_json as path_to_json
from .export import path_to_ros_yaml as path_to_ros_yaml
