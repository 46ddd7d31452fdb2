"""Path tracking (paper Sec 2.4, 3.1, 4.4): the differential-drive robot (Eq 16-17), the Dynamic
Window Approach with stuck recovery, a world with moving and unknown static obstacles, the
simulation loop, and the paper's Section 4.4 scenario.

One concern per module: :mod:`.robot`, :mod:`.path` (the tracked polyline), :mod:`.dwa` (window,
rollouts, one step), :mod:`.tracker` (following a path with stuck recovery), :mod:`.world`, :mod:`.simulate`,
:mod:`.scenario`, :mod:`.disturbances` (pose noise, delay, slip, sensing noise, pedestrians, small
obstacles), :mod:`.safety_filter` (the DWA command's worst-case check), :mod:`.estimation` (an EKF),
:mod:`.strategies` (beta and the heuristic weight for re-plans) and :mod:`.tracking_metrics`
(path-following error, oscillation).
"""

from .disturbances import Actuation as Actuation
from .disturbances import Disturbances as Disturbances
from .disturbances import Pedestrians as Pedestrians
from .disturbances import PoseNoise as PoseNoise
from .disturbances import RangeSensing as RangeSensing
from ..clearance.field import ClearanceField as ClearanceField
from ..clearance.field import clearance_field as clearance_field
from .dwa import DwaParams as DwaParams
from .dwa import DwaStep as DwaStep
from .dwa import RecoveryParams as RecoveryParams
from .dwa import dwa_step as dwa_step
from .dwa import dynamic_window as dynamic_window
from .path import TrackPath as TrackPath
from .robot import RobotParams as RobotParams
from .robot import RobotState as RobotState
from .robot import arc_rollout as arc_rollout
from .robot import arc_step as arc_step
from .robot import euler_step as euler_step
from .scenario import Scenario as Scenario
from .scenario import ScenarioParams as ScenarioParams
from .scenario import TrackingRun as TrackingRun
from .scenario import paper_scenario as paper_scenario
from .scenario import plan_for_tracking as plan_for_tracking
from .scenario import run_tracking as run_tracking
from .simulate import Event as Event
from .simulate import SimParams as SimParams
from .simulate import TrackMetrics as TrackMetrics
from .simulate import TrackResult as TrackResult
from .simulate import simulate as simulate
from .tracker import DwaTracker as DwaTracker
from .tracker import TrackerOutput as TrackerOutput
from .tracking_run import placed_world as placed_world
from .tracking_run import tracking_run as tracking_run
from .world import MovingObstacle as MovingObstacle
from .world import World as World
from .world import WorldState as WorldState

__all__ = [
    "ClearanceField", "DwaParams", "DwaStep", "DwaTracker", "TrackerOutput", "RecoveryParams", "TrackPath", "clearance_field",
    "dwa_step", "dynamic_window", "RobotParams", "RobotState", "arc_rollout", "arc_step", "euler_step",
    "Scenario", "ScenarioParams", "TrackingRun", "paper_scenario", "plan_for_tracking", "run_tracking",
    "Event", "SimParams", "TrackMetrics", "TrackResult", "simulate", "MovingObstacle", "World", "WorldState",
    "Actuation", "Disturbances", "Pedestrians", "PoseNoise", "RangeSensing", "tracking_run", "placed_world",
]
