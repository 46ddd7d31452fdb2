"""The 3-D scene: layers drawn into a viser scene, click/camera geometry, meshes, floor overlays,
scene export. See studio/README.md for one line per module."""
