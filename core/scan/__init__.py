"""Tunnel scans in 3-D: a mesh or point cloud in; the floor, the roadway axis and an occupancy grid
out; shotcrete to the design profile; spraying the real rib and roof.

One concern per module: :mod:`~core.scan.headers` (size caps from headers), :mod:`~core.scan.load`
(the loaders), :mod:`~core.scan.frame` (floor plane and roadway axis), :mod:`~core.scan.occupancy`
(the grid), :mod:`~core.scan.surface` (the faces in the roadway frame), :mod:`~core.scan.profile`
(design profiles), :mod:`~core.scan.thickness` (fill, layer, under-break), :mod:`~core.scan.raycast`
(3-D line of sight), :mod:`~core.scan.coverage` (spraying the real surface),
:mod:`~core.scan.pipeline` (scan to grid to spray plan), :mod:`~core.scan.synthetic` (a test
roadway with known answers).
Headless: numpy, scipy, numba, trimesh.
"""

from .errors import ScanFormatError as ScanFormatError
from .errors import ScanTooLarge as ScanTooLarge
from .frame import RoadwayFrame as RoadwayFrame
from .frame import find_floor as find_floor
from .frame import roadway_frame as roadway_frame
from .headers import SCAN_SUFFIXES as SCAN_SUFFIXES
from .headers import ScanLimits as ScanLimits
from .load import Scan as Scan
from .load import load_scan as load_scan
from .occupancy import GridParams as GridParams
from .occupancy import points_to_grid as points_to_grid
from .profile import DesignProfile as DesignProfile
from .profile import arch_profile as arch_profile
from .profile import load_profile as load_profile
from .profile import median_profile as median_profile
from .pipeline import PreparedScan as PreparedScan
from .pipeline import ScanSpray as ScanSpray
from .pipeline import prepare_scan as prepare_scan
from .pipeline import scan_grid as scan_grid
from .pipeline import spray_scan as spray_scan
from .raycast import RayCaster as RayCaster
from .surface import Surface as Surface
from .thickness import Thickness as Thickness
from .thickness import ThicknessParams as ThicknessParams
from .thickness import thickness as thickness

__all__ = [
    "DesignProfile", "GridParams", "PreparedScan", "RayCaster", "ScanSpray", "RoadwayFrame", "SCAN_SUFFIXES", "Scan", "ScanFormatError",
    "ScanLimits", "ScanTooLarge", "Surface", "Thickness", "ThicknessParams", "arch_profile", "find_floor",
    "load_profile", "load_scan", "median_profile", "points_to_grid", "prepare_scan", "roadway_frame", "scan_grid",
    "spray_scan", "thickness",
]
