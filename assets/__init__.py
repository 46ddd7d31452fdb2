"""Bundled data: the default coal-mine roadway map and the preset maps (``assets/README.md``).

Installed as the package ``spraypath.assets``; use :func:`spraypath.core.assets.asset_path` to find a file.
The robot the studio draws is not a file here: it is built from trimesh primitives, scaled to the
robot's radius, by ``studio.scene.meshing.robot_parts``.
"""
