"""Clearance: the distance from a point, a segment or a cell centre to the nearest obstacle *square*.

One question, one package; every stage (the grid, the safety profile, the B-spline, the DWA, the
tracking scenario) asks it here.

* :mod:`.squares`: exact geometry. Point/segment-to-box distances (numba), the exact centre
  clearance field of a whole grid in ``O(H W)`` (:func:`square_clearance_cells`), capped exact scans
  for points and polyline edges (:func:`point_clearance_cells`, :func:`edge_clearance_cells`,
  :func:`polyline_clearance_m`), and the footprint threshold of a disc robot
  (:func:`footprint_radius_cells`).
* :mod:`.field`: the DWA's :class:`ClearanceField`, exact at any point of the plane, for many
  queries per control step.
"""

from .field import ClearanceField as ClearanceField
from .field import clearance_field as clearance_field
from .field import lattice_subdivision as lattice_subdivision
from .squares import clearance_capped_m as clearance_capped_m
from .squares import edge_clearance_cells as edge_clearance_cells
from .squares import footprint_radius_cells as footprint_radius_cells
from .squares import node_clearance_cells as node_clearance_cells
from .squares import point_box_distance as point_box_distance
from .squares import point_clearance_cells as point_clearance_cells
from .squares import point_segment_distance as point_segment_distance
from .squares import polyline_clearance_m as polyline_clearance_m
from .squares import segment_box_distance as segment_box_distance
from .squares import square_clearance_cells as square_clearance_cells

__all__ = [
    "ClearanceField", "clearance_field", "lattice_subdivision", "clearance_capped_m", "edge_clearance_cells",
    "footprint_radius_cells", "node_clearance_cells", "point_box_distance", "point_clearance_cells",
    "point_segment_distance", "polyline_clearance_m", "segment_box_distance", "square_clearance_cells",
]
