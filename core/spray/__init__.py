"""Spray coverage: what a planned path lets the shotcrete robot spray, a plan of spray stations,
and a spray-pass route that keeps the best stand-off (docs/paper-notes.md, "Spray coverage").
Headless: numpy, scipy, numba."""

from .coverage import QUALITY as QUALITY
from .coverage import CoverageResult as CoverageResult
from .coverage import coverage_from_poses as coverage_from_poses
from .coverage import nozzle_points as nozzle_points
from .coverage import poses_along as poses_along
from .coverage import spray_coverage as spray_coverage
from .coverage import uncovered_polylines as uncovered_polylines
from .params import SprayParams as SprayParams
from .plan import PassResult as PassResult
from .plan import SprayPlan as SprayPlan
from .plan import Station as Station
from .plan import spray_plan as spray_plan
from .plan import standoff_pass as standoff_pass
from .report import spray_report as spray_report
from .report import stations_csv as stations_csv
from .timeline import SprayFrame as SprayFrame
from .timeline import SprayTimeline as SprayTimeline
from .timeline import spray_timeline as spray_timeline
from .surfaces import Band as Band
from .surfaces import RoofSection as RoofSection
from .surfaces import Surfaces as Surfaces
from .surfaces import build_surfaces as build_surfaces
from .surfaces import rib_cells as rib_cells
from .surfaces import roof_section as roof_section

__all__ = [
    "QUALITY", "Band", "CoverageResult", "PassResult", "RoofSection", "SprayParams", "SprayPlan", "Station",
    "Surfaces", "build_surfaces", "coverage_from_poses", "nozzle_points", "poses_along", "rib_cells", "roof_section",
    "spray_coverage", "spray_plan", "spray_report", "spray_timeline", "SprayFrame", "SprayTimeline", "standoff_pass", "stations_csv", "uncovered_polylines",
]
