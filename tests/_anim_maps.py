"""Small maps shared by the animation and comparison tests (not a test module)."""

from __future__ import annotations

from spraypath.core.generators import tunnel_map


def small_tunnel():
    """A 40 x 25-cell roadway (0.4 m cells): one unsafe segment on the fused pipeline's A* path,
    and a Sec 4.4 tracking run (seed 0) with a mover and an unknown obstacle that reaches the goal."""
    return tunnel_map(0, resolution=0.4, length_m=16, height_m=10, return_roadway=False, roadway_centre_y_m=5.0,
                      crosscut_spacing_m=100.0, branch_count=0)
