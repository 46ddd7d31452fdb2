"""spraypath studio: the interactive viser front end. Thin: it holds session state and draws;
every number it shows is computed by :mod:`core`.

Importing this package does not import viser; :mod:`studio.app` does.
"""
