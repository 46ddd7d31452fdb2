"""Map readers, writers and generators (minimal: errors and MovingAI; H2 extends this module)."""

from .errors import MapFormatError as MapFormatError
from .movingai import Scenario as Scenario
from .movingai import load_movingai_map as load_movingai_map
from .movingai import load_movingai_scen as load_movingai_scen
