"""Bundled data: the default coal-mine roadway map, presets and the robot mesh.

Installed as the package ``spraypath_assets``; use :func:`core.assets.asset_path` to find a file.
"""
