"""spraypath studio: the interactive viser front end. Thin: it holds session state and draws;
every number it shows is computed by :mod:`core`.

Importing this package does not import viser; :mod:`studio.app` does.
"""

# numba's cache folder is keyed by the sources (core/_numba_cache.py) before any studio kernel
# (studio/scene/meshing.py) is decorated.
from spraypath.core import _numba_cache as _numba_cache
