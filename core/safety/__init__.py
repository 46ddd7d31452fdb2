"""Path safety: unsafe segments (Sec 2.3.2), Q-learning re-planning (Eq 11-15), clearance-keeping
B-spline smoothing (Eq 8-10), and the fused pipeline of Fig 1."""

from .bspline import BSplineParams as BSplineParams
from .bspline import SmoothResult as SmoothResult
from .bspline import polyline_clearance_m as polyline_clearance_m
from .bspline import smooth_bspline as smooth_bspline
from .pipeline import MODES as MODES
from .pipeline import PipelineParams as PipelineParams
from .pipeline import PipelineResult as PipelineResult
from .pipeline import StageMetrics as StageMetrics
from .pipeline import run_pipeline as run_pipeline
from .qlearning import ACTIONS as ACTIONS
from .qlearning import QLearningParams as QLearningParams
from .qlearning import QLearningTrace as QLearningTrace
from .qlearning import RepairResult as RepairResult
from .qlearning import SegmentRepair as SegmentRepair
from .qlearning import repair_path as repair_path
from .qlearning import replan_segment as replan_segment
from .segments import UnsafeSegment as UnsafeSegment
from .segments import find_unsafe_segments as find_unsafe_segments

__all__ = [
    "ACTIONS", "BSplineParams", "MODES", "PipelineParams", "PipelineResult", "QLearningParams", "QLearningTrace",
    "RepairResult", "SegmentRepair", "SmoothResult", "StageMetrics", "UnsafeSegment", "find_unsafe_segments",
    "polyline_clearance_m", "repair_path", "replan_segment", "run_pipeline", "smooth_bspline",
]
