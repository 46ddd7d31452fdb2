"""The 3-D scene: layers drawn into a viser scene, camera framing, click geometry, meshes, floor
overlays, scene export. See studio/README.md for one line per module."""
